"""SF-ODNav's agent side: Table I's recipes, the run configuration, augmentation, φ and the saved model.

- :data:`VARIANTS`: what each Table I row trains (encoder loss weights, the n of eq. 7, eq. 8's perturbation).
- :class:`SFODNavConfig`: one run (world, renders, γ / n / σ / margins, batch sizes).
- :func:`augment`: the paper's augmentation (Sec. III-B); :func:`embed`: L2-normalised φ of images.
- :class:`SFODNavModel`: the frozen encoder and the successor features (``weights.safetensors``), with
  :func:`load_sfodnav` and :func:`check_matches` (a model is tied to its world and image size).

Training is :mod:`kgnav.systems.sfodnav.learner`; the all-pairs evaluation :mod:`kgnav.systems.sfodnav.evaluate`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor, nn

from kgnav.envs.grid_env import layout
from kgnav.envs.grid_images import ImageConfig, images_for
from kgnav.errors import ConfigError, UnknownComponent
from kgnav.graph.grid import GridWorld
from kgnav.nn.checkpoint import WEIGHTS, mark_complete, read_run, save_weights, with_prefix
from kgnav.systems.sfodnav.encoder import Reconstruction, SFConfig, SiameseHead, StateEncoder
from kgnav.systems.sfodnav.successor import SuccessorFeatures

__all__ = [
    "VARIANTS",
    "EncoderModel",
    "Recipe",
    "SFODNavConfig",
    "SFODNavModel",
    "augment",
    "check_matches",
    "embed",
    "load_sfodnav",
    "to_tensor",
    "world_images",
]


@dataclass(frozen=True)
class Recipe:
    """What a variant trains: loss weights of the encoder, the n of eq. 7, and eq. 8's perturbation."""

    recon: float
    siamese: float
    contrastive: float
    n_step: int
    perturb: bool


VARIANTS = {
    "sfodnav": Recipe(1.0, 1.0, 1.0, 3, True),
    "no-recon": Recipe(0.0, 1.0, 1.0, 3, True),
    "no-siamese": Recipe(1.0, 0.0, 1.0, 3, True),
    "no-contrastive": Recipe(1.0, 1.0, 0.0, 3, True),
    "no-multistep": Recipe(1.0, 1.0, 1.0, 1, True),
    "no-perturbation": Recipe(1.0, 1.0, 1.0, 3, False),
    "dsfn": Recipe(1.0, 0.0, 0.0, 1, False),
    "dsfn-siamese": Recipe(0.0, 1.0, 0.0, 1, False),
}
"""SF-ODNav Table I's rows: the method, its ablations and the two successor-feature baselines."""
Variant = Literal[
    "sfodnav", "no-recon", "no-siamese", "no-contrastive", "no-multistep", "no-perturbation", "dsfn", "dsfn-siamese"
]
"""A :data:`VARIANTS` name (a checked choice on the command line)."""
World = Literal["env1", "env2", "env2-842", "X1", "X2", "E1", "E2", "E3", "tiny"]
"""A world or region of :mod:`kgnav.graph.grid_layouts` (``LAYOUTS`` and ``REGIONS``; a checked choice)."""


@dataclass(frozen=True)
class SFODNavConfig:
    """One SF-ODNav run.

    Attributes:
        variant: A :data:`VARIANTS` name.
        world: The world or region the successor features learn (``"env1"``, ``"X2"``, ``"E3"``, ...).
        encoder_worlds: Worlds whose images train the encoder (default: ``world``; Fig. 5 uses others).
        image: Image size and appearance variation of the training renders.
        scene_seed: The layout seed of the renders (terrain, landmarks).
        appearance_seed: The appearance seed of the training renders (evaluation uses others).
        sf: γ, n, σ and the margins (``n_step`` is set by the variant).
        pair_batch: Siamese pairs per encoder update.
        sf_batch: (state, action) samples per successor-feature update. 1,024: the greedy policy of eq. 10
            needs precise ψ, and larger batches bring the network nearer its exact ceiling (env1, three
            encoders: +2.0, −0.2 and +1.6 points of OSR against 256, e.g. 9.5 → 11.5 % of a 16.1 %
            ceiling; X2: 18 % at 256 and 24 % at 4,096, of 31 %). The SF stage then takes about 7 minutes
            on one core.
        target_every: Updates between copies of the target network (Sec. III-C: "fixed intervals").
        augment_copies: Augmented renders per state and variant kept for eq. 8's perturbation. The network's
            inputs are drawn from them and the observed renders (our reading: the identity is one of
            augment()'s draws). Without the observed renders among them, the network is never shown the
            φ it is evaluated on: on the probe's world (192 states) that cost 5 points of OSR.
        drop_near: The checked pair rule (drop "unachievable" pairs within this many steps; ``None``: the
            paper's rule).
        same_heading: Keep only the "achievable" pairs that face the origin's heading. Our reading of the
            paper's rule on these renders: a forward camera at the same cell turned 90° sees other cells,
            so three in four of the rule's achievable pairs (only 26 % keep the heading) share no pixels,
            and pulling them together (L_S, L_C) teaches φ to ignore the view; the paper's street images
            overlap across short moves. ``False``: every achievable pair of the rule.
        channels: Width of the encoder's first convolution.
        hidden: Width of the DSFN's hidden layers.
        sf_lr: The successor-feature stage's learning rate (Adam(W)); the paper searches it with a genetic
            algorithm (Sec. III-C) and gives no value.
        sf_lr_end: Its linear decay over the stage's budget, to ``sf_lr × sf_lr_end`` (1: constant). The
            greedy policy of eq. 10 reads differences between the actions' ψ, about a quarter of ψ's norm,
            and a constant rate leaves them noisy.
    """

    variant: Variant = "sfodnav"
    world: World = "env1"
    encoder_worlds: tuple[World, ...] = ()
    image: ImageConfig = field(default_factory=lambda: ImageConfig(variants=4))
    scene_seed: int = 0
    appearance_seed: int = 0
    sf: SFConfig = field(default_factory=SFConfig)
    pair_batch: int = 64
    sf_batch: int = 1024
    target_every: int = 100
    augment_copies: int = 2
    drop_near: int | None = None
    same_heading: bool = True
    channels: int = 32
    hidden: int = 512
    sf_lr: float = 3e-4
    sf_lr_end: float = 1.0

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise UnknownComponent("SF-ODNav variant", self.variant, list(VARIANTS))
        for name in ("pair_batch", "sf_batch", "target_every", "augment_copies"):
            if getattr(self, name) < 1:
                raise ConfigError(name, getattr(self, name), fix="1 or more")
        for w in (self.world, *self.encoder_worlds):
            layout(w)  # unknown names list the valid ones
        if not (math.isfinite(self.sf_lr) and self.sf_lr > 0):
            raise ConfigError("sf_lr", self.sf_lr, fix="a positive, finite learning rate (e.g. 1e-3)")
        if not (math.isfinite(self.sf_lr_end) and 0.0 <= self.sf_lr_end <= 1.0):
            raise ConfigError("sf_lr_end", self.sf_lr_end, fix="a factor in [0, 1] (1: a constant learning rate)")

    @property
    def recipe(self) -> Recipe:
        """The variant's recipe."""
        return VARIANTS[self.variant]

    @property
    def sf_config(self) -> SFConfig:
        """γ, σ and the margins with the variant's n."""
        return replace(self.sf, n_step=self.recipe.n_step)

    @property
    def encoder_on(self) -> tuple[str, ...]:
        """The worlds the encoder trains on."""
        return self.encoder_worlds or (self.world,)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        out = asdict(self)
        out["encoder_worlds"] = list(self.encoder_worlds)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SFODNavConfig:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        image = dict(d["image"])
        image.setdefault("district", 0.0)  # a run from before the districts: its renders had none
        d.setdefault("same_heading", False)  # and its pairs were the rule's, every heading
        d.setdefault("sf_lr", 3e-4)  # and its successor features trained at a constant 3e-4
        image["district_scales"] = tuple(image.get("district_scales", ImageConfig.district_scales))
        d["image"] = ImageConfig(**image)
        d["sf"] = SFConfig(**d["sf"])
        d["encoder_worlds"] = tuple(d.get("encoder_worlds", ()))
        return cls(**d)


def augment(images: Tensor, generator: torch.Generator, strength: float = 1.0) -> Tensor:
    """SF-ODNav's augmentation (Sec. III-B): HSV-like colour jitter, translation, scaling, rotation, cropping.

    Colour: brightness × U(0.8, 1.2), saturation blended ± 20 %, a per-channel (hue-like) gain N(1, 0.03²).
    Geometry: one affine warp per image — translation ± 5 % of the size, scale 0.95-1.05, rotation ± 3°
    (its zoom crops the border; pixels from outside repeat the edge).

    Args:
        images: ``(B, 3, H, W)`` in [0, 1].
        generator: The random source (seeded by the learner).
        strength: Scales every range (0: the identity).
    """
    b, dev = images.shape[0], images.device

    def u(*shape: int) -> Tensor:
        return torch.rand(*shape, generator=generator).to(dev) * 2 - 1

    gray = images.mean(1, keepdim=True)
    sat = 1 + 0.2 * strength * u(b, 1, 1, 1)
    out = gray + (images - gray) * sat
    out = out * (1 + 0.2 * strength * u(b, 1, 1, 1)) * (1 + 0.03 * strength * u(b, 3, 1, 1))
    angle = torch.deg2rad(torch.tensor(3.0)) * strength * u(b)
    scale = 1 + 0.05 * strength * u(b)
    shift = 0.05 * strength * u(b, 2) * 2  # affine_grid coordinates span 2
    cos, sin = torch.cos(angle) / scale, torch.sin(angle) / scale
    theta = torch.stack([torch.stack([cos, -sin, shift[:, 0]], 1), torch.stack([sin, cos, shift[:, 1]], 1)], 1)
    grid = F.affine_grid(theta, list(out.shape), align_corners=False)
    out = F.grid_sample(out, grid, padding_mode="border", align_corners=False)
    return out.clamp(0, 1)


class EncoderModel(nn.Module):
    """φ and its training heads: the encoder, the reconstruction decoder and the siamese head."""

    def __init__(self, cfg: SFODNavConfig) -> None:
        super().__init__()
        h, w, d = cfg.image.height, cfg.image.width, cfg.sf.dim
        self.encoder = StateEncoder(h, w, d, cfg.channels)
        self.decoder = Reconstruction(h, w, d, cfg.channels)
        self.siamese = SiameseHead(d)


def world_images(world: str, cfg: SFODNavConfig, appearance_seed: int | None = None) -> NDArray[np.uint8]:
    """``(variants, S, H, W, 3)`` renders of ``world``."""
    grid = layout(world)
    seed = cfg.appearance_seed if appearance_seed is None else appearance_seed
    return images_for(grid, cfg.scene_seed, cfg.image, seed).every_variant()


def to_tensor(images: NDArray[np.uint8] | Tensor) -> Tensor:
    """``(N, H, W, 3)`` uint8 images as ``(N, 3, H, W)`` floats in [0, 1]."""
    t = torch.as_tensor(images)
    return t.permute(0, 3, 1, 2).float() / 255.0


@torch.no_grad()
def embed(
    encoder: StateEncoder,
    images: NDArray[np.uint8] | Tensor,
    batch: int = 512,
    transform: Callable[[Tensor], Tensor] | None = None,
) -> Tensor:
    """L2-normalised φ of ``(N, H, W, 3)`` uint8 images (the input of the successor features).

    ``transform`` is applied to each batch of ``(B, 3, H, W)`` floats first (eq. 8's augmented renders).
    """
    encoder.eval()
    dev = next(encoder.parameters()).device
    images = torch.as_tensor(images)
    out = []
    for k in range(0, len(images), batch):
        x = to_tensor(images[k : k + batch]).to(dev)
        out.append(F.normalize(encoder(x if transform is None else transform(x)), dim=1))
    return torch.cat(out)


@dataclass
class SFODNavModel:
    """A trained SF-ODNav: the frozen encoder and the successor features, with what they were trained on."""

    config: SFODNavConfig
    encoder: StateEncoder
    sf: SuccessorFeatures

    @torch.no_grad()
    def psi(self, images: NDArray[np.uint8] | Tensor) -> Tensor:
        """ψ(φ(s), ·) of ``(N, H, W, 3)`` images: ``(N, 4, D)``."""
        self.sf.eval()
        phi = embed(self.encoder, images)
        out: Tensor = self.sf(phi.to(next(self.sf.parameters()).device))
        return out

    def save(self, folder: str | Path, complete: bool = True) -> Path:
        """Write the run folder's weights, then ``COMPLETE`` if ``complete``.

        ``weights.safetensors`` holds the encoder's and the SF layers' tensors (``encoder.*``, ``sf.*``):
        what the ``sfodnav`` planner and ``kgnav render`` load.
        """
        folder = Path(folder)
        cfg = self.config
        tensors = {
            **{f"encoder.{k}": v for k, v in self.encoder.state_dict().items()},
            **{f"sf.{k}": v for k, v in self.sf.state_dict().items()},
        }
        meta = {"system": "sfodnav", "config": cfg.to_dict(), "trained_on": _trained_on(cfg)}
        save_weights(folder / WEIGHTS, tensors, meta)
        if complete:
            mark_complete(folder, {"system": "sfodnav"})
        return folder / WEIGHTS


def _trained_on(cfg: SFODNavConfig) -> dict[str, Any]:
    from kgnav.envs.grid_images import FOREST_COLUMNS

    parent = getattr(layout(cfg.world), "parent", None)
    root = parent.name if parent is not None else cfg.world
    return {
        "world": cfg.world,
        "image": [cfg.image.height, cfg.image.width],
        "palette": "forest+grassland" if root in FOREST_COLUMNS else "grassland",
    }


def load_sfodnav(run: str | Path, device: str = "cpu", allow_partial: bool = False) -> SFODNavModel:
    """The model of a ``kgnav train sfodnav`` run folder (its ``weights.safetensors``)."""
    state = read_run(run, what="SF-ODNav model", device=device, system="sfodnav", allow_partial=allow_partial)
    encoder_state, sf_state = with_prefix(state["model"], "encoder."), with_prefix(state["model"], "sf.")
    if "config" not in state or not encoder_state or not sf_state:
        raise ConfigError("checkpoint", str(run), fix="a run folder of `kgnav train sfodnav` (not one of its stages)")
    cfg = SFODNavConfig.from_dict(state["config"])
    encoder = StateEncoder(cfg.image.height, cfg.image.width, cfg.sf.dim, cfg.channels)
    encoder.load_state_dict(encoder_state)
    sf = SuccessorFeatures(cfg.sf.dim, 4, cfg.hidden)
    sf.load_state_dict(sf_state)
    return SFODNavModel(cfg, encoder.to(device).eval(), sf.to(device).eval())


def check_matches(model: SFODNavModel, world: GridWorld | str, image_shape: Sequence[int], where: str) -> None:
    """Refuse a world or image size a checkpoint was not trained on (``ConfigError`` naming both).

    Regions of the world the successor features learnt (``X2`` of ``env1``) are a world change too: ψ
    encodes the dynamics of the world it was trained on.
    """
    name = world if isinstance(world, str) else world.name
    trained = _trained_on(model.config)
    if name != trained["world"]:
        raise ConfigError(
            "world",
            f"{name} (the checkpoint {where} was trained on {trained['world']})",
            fix=f"run on --world {trained['world']}, or train SF layers on {name}",
        )
    h, w = int(image_shape[0]), int(image_shape[1])
    if [h, w] != trained["image"]:
        th, tw = trained["image"]
        raise ConfigError(
            "image size",
            f"{h}x{w} (the checkpoint {where} was trained on {th}x{tw})",
            fix=f"render {th}x{tw} images (ImageConfig(height={th}, width={tw}))",
        )
