"""Procedural houses as rasters: walls with door gaps, object boxes of their sizes, free space, geodesics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from kgnav.envs import make
from kgnav.envs.camera import raycast
from kgnav.envs.house_raster import ROBOT_RADIUS, geodesic, house_raster, read_object_sizes
from kgnav.errors import DataFormatError


@pytest.fixture(scope="module")
def house():  # type: ignore[no-untyped-def]
    scene = make("house", episodes=4).tasks.house(0)  # type: ignore[attr-defined]
    return scene, house_raster(scene)


def test_every_shipped_class_has_a_size() -> None:
    from kgnav.envs.house import HousePriors

    sizes = read_object_sizes()
    assert set(HousePriors().objects) <= set(sizes) and all(min(s) > 0 for s in sizes.values())


def test_walls_doors_objects_and_free_space(house) -> None:  # type: ignore[no-untyped-def]
    scene, hr = house
    r = hr.raster
    assert (r.label == 1).sum() > 1000 and np.allclose(r.height[r.label == 1], 2.5)
    assert hr.doors.sum() > 0 and (r.label[hr.doors] != 1).all()  # no wall in a door gap
    obj = next(o for o in scene.objects if o.position is not None)
    row, col = hr.cell(obj.position[0], obj.position[1])
    assert r.height[row, col] > 0 and not hr.free[row, col]
    assert r.label[row, col] >= 2  # an object (the tallest on that cell)
    # free space keeps the robot's radius from every obstacle
    blocked_rows, blocked_cols = np.nonzero(r.height > 0)
    free_rows, free_cols = np.nonzero(hr.free)
    pick = np.random.default_rng(0).choice(free_rows.size, 200)
    for i in pick:
        d = np.hypot(blocked_rows - free_rows[i], blocked_cols - free_cols[i]).min() * r.resolution
        assert d > ROBOT_RADIUS - 1e-9


def test_rooms_connect_through_doors_and_geodesic_is_no_shorter_than_straight(house) -> None:  # type: ignore[no-untyped-def]
    scene, hr = house
    goal = hr.raster.label == 2 + hr.classes.index(scene.objects[0].name)
    g = geodesic(hr.free, goal, hr.raster.resolution)
    assert np.isfinite(g[hr.free]).mean() > 0.99  # every room is reachable through its doors
    rows, cols = np.nonzero(hr.free & np.isfinite(g))
    gr, gc = np.nonzero(goal)
    for i in np.random.default_rng(1).choice(rows.size, 50):
        straight = np.hypot(gr - rows[i], gc - cols[i]).min() * hr.raster.resolution - 1.0
        assert g[rows[i], cols[i]] >= straight - 0.1


def test_the_camera_sees_the_house(house) -> None:  # type: ignore[no-untyped-def]
    _, hr = house
    import scipy.ndimage as ndi

    row, col = np.unravel_index(np.argmax(ndi.distance_transform_edt(hr.free)), hr.free.shape)  # mid-room
    x = hr.raster.origin[0] + (col + 0.5) * hr.raster.resolution
    y = hr.raster.origin[1] + (row + 0.5) * hr.raster.resolution
    views = [raycast(hr.raster, (x, y, k * math.pi / 4)) for k in range(8)]
    assert all(np.isfinite(depth).mean() > 0.3 for depth, _ in views)  # at least the floor, every way
    assert all((labels == 0).any() for _, labels in views)
    assert any((labels == 1).any() for _, labels in views)  # walls


def test_a_bad_size_table(tmp_path: Path) -> None:
    bad = tmp_path / "sizes.csv"
    bad.write_text("class,width,depth,height\nbed,1.6,2.0,0.6\nsofa,2.0,-1,0.8\n")
    with pytest.raises(DataFormatError, match=r"sizes.csv:3"):
        read_object_sizes(str(bad))
