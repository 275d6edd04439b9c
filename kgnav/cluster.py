"""Joining Ray: a local cluster or a running one, for evaluation workers and training learners alike."""

from __future__ import annotations

from typing import Any

from kgnav.errors import DataNotFound

__all__ = ["connect_ray"]


def connect_ray(address: bool | str, cpus: int) -> Any:
    """The ``ray`` module, initialised: the cluster at ``address`` (a string) or a local one of ``cpus`` CPUs.

    An initialised Ray (a caller's own ``ray.init``) is used as it is.

    Raises:
        DataNotFound: If Ray is not installed (the ``distributed`` extra).
    """
    try:
        import ray
    except ImportError:
        raise DataNotFound("ray", what="Ray", fix="pip install 'kgnav[distributed]'") from None
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "ignore_reinit_error": True}
        if isinstance(address, str) and address != "local":
            kwargs["address"] = address
        else:
            kwargs["num_cpus"] = max(cpus, 1)
        ray.init(**kwargs)
    return ray
