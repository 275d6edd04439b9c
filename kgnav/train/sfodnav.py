"""Training SF-ODNav on the shared loop: the encoder (L_R + L_S + L_C), then the successor-feature layers.

Two learners, each run by :func:`kgnav.train.loop.train_loop` into its own folder of the run
(``RUN/encoder``, ``RUN/sf``: ``checkpoint.pt``, ``log.csv``, ``config.json``), and the bundle the
``sfodnav`` planner loads (``RUN/model.pt``):

1. :class:`EncoderLearner` (SF-ODNav Sec. III-B): each update draws siamese pairs cut from 200-step random
   walks (:func:`~kgnav.graph.grid_walks.siamese_pairs`), shows each state in a random appearance variant,
   augments it (HSV-like colour jitter, translation, scaling, rotation: an affine warp) and minimises the
   variant's weighted sum of L_R (reconstruction MSE), L_S (siamese cross-entropy) and L_C (eq. 4).
2. :class:`SuccessorLearner` (Sec. III-C): the encoder frozen, every state's φ precomputed (each
   appearance variant, plus augmented copies for eq. 8's perturbation); each update draws states and
   valid actions, follows the uniform random policy π̄ over valid actions (stay included) for n steps
   and regresses ψ(φ̃(s), a) on eq. 7's n-step target against a target network copied every
   ``target_every`` updates.

Our readings, where the paper is silent: φ is L2-normalised before the successor features (L_C trains
its cosine geometry, and the noise σ of eq. 8 is then relative to a unit vector); the cumulants are scaled
by (1 − γ), which leaves every argmax of eq. 10 unchanged and keeps ψ near unit size; the training
states are drawn uniformly with a uniformly drawn valid first action (the distribution of the paper's
walks' (state, action) pairs covers the same set; drawing it directly covers it evenly).

Variants (Table I): ``sfodnav`` (all three losses, n = 3, perturbation), its ablations ``no-recon``,
``no-siamese``, ``no-contrastive``, ``no-multistep`` (n = 1), ``no-perturbation``, and the baselines
``dsfn`` (reconstruction only, one-step TD, Kulkarni et al.) and ``dsfn-siamese`` (siamese loss only,
one-step TD, Zhang et al.).
"""

from __future__ import annotations

import copy
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor, nn

from kgnav.envs.grid_env import layout
from kgnav.envs.grid_images import ImageConfig, images_for
from kgnav.errors import ConfigError, UnknownComponent
from kgnav.graph.grid import GridWorld
from kgnav.graph.grid_walks import WALK_STEPS, random_walks, siamese_pairs
from kgnav.nn.checkpoint import read_checkpoint, save_checkpoint
from kgnav.nn.sf_encoder import Reconstruction, SFConfig, SiameseHead, StateEncoder, contrastive_loss
from kgnav.nn.successor import SuccessorFeatures, policy_average, sf_targets

from .loop import LoopSpec, Update, train_loop
from .sf_variants import VARIANTS, Recipe

__all__ = [
    "VARIANTS",
    "EncoderLearner",
    "SFODNavConfig",
    "SFODNavModel",
    "SuccessorLearner",
    "augment",
    "check_matches",
    "evaluate_sfodnav",
    "load_sfodnav",
    "state_features",
    "train_sfodnav",
]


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
        sf_batch: (state, action) samples per successor-feature update.
        target_every: Updates between copies of the target network (Sec. III-C: "fixed intervals").
        augment_copies: Augmented renders per state and variant kept for eq. 8's perturbation.
        drop_near: The checked pair rule (drop "unachievable" pairs within this many steps; ``None``: the
            paper's rule).
        channels: Width of the encoder's first convolution.
        hidden: Width of the DSFN's hidden layers.
    """

    variant: str = "sfodnav"
    world: str = "env1"
    encoder_worlds: tuple[str, ...] = ()
    image: ImageConfig = field(default_factory=lambda: ImageConfig(variants=4))
    scene_seed: int = 0
    appearance_seed: int = 0
    sf: SFConfig = field(default_factory=lambda: SFConfig(sigma=0.02))
    pair_batch: int = 64
    sf_batch: int = 256
    target_every: int = 100
    augment_copies: int = 2
    drop_near: int | None = None
    channels: int = 32
    hidden: int = 512

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise UnknownComponent("SF-ODNav variant", self.variant, list(VARIANTS))
        for name in ("pair_batch", "sf_batch", "target_every", "augment_copies"):
            if getattr(self, name) < 1:
                raise ConfigError(name, getattr(self, name), fix="1 or more")
        for w in (self.world, *self.encoder_worlds):
            layout(w)  # unknown names list the valid ones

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
        d["image"] = ImageConfig(**d["image"])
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


def _images(world: str, cfg: SFODNavConfig, appearance_seed: int | None = None) -> NDArray[np.uint8]:
    """``(variants, S, H, W, 3)`` renders of ``world``."""
    grid = layout(world)
    seed = cfg.appearance_seed if appearance_seed is None else appearance_seed
    return images_for(grid, cfg.scene_seed, cfg.image, seed).every_variant()


def _to_tensor(images: NDArray[np.uint8] | Tensor) -> Tensor:
    t = torch.as_tensor(images)
    return t.permute(0, 3, 1, 2).float() / 255.0


class EncoderLearner:
    """SF-ODNav's encoder on the shared loop (see the module docstring).

    Args:
        cfg: The run's configuration.
        seed: Seeds the walks, the batches and the augmentation.
        device: Where the model trains.
    """

    columns = ("l_r", "l_s", "l_c", "pair_acc")

    def __init__(self, cfg: SFODNavConfig, seed: int = 0, device: str = "cpu") -> None:
        self.cfg, self.seed, self.device = cfg, seed, torch.device(device)
        torch.manual_seed(seed)
        self._model = EncoderModel(cfg)
        self.images: list[Tensor] = []  # per world: (V, S, H, W, 3) uint8
        pairs = []
        for k, name in enumerate(cfg.encoder_on):
            world = layout(name)
            self.images.append(torch.from_numpy(_images(name, cfg)))
            walks = random_walks(world, WALK_STEPS, stay=False, seed=seed * 1000 + k)
            dist = world.step_distances if cfg.drop_near is not None else None
            s1, s2, y = siamese_pairs(walks, drop_near=cfg.drop_near, distances=dist)
            pairs.append(np.stack([np.full_like(s1, k), s1, s2, y], 1))
        self.pairs = np.concatenate(pairs)
        self.rng = np.random.default_rng([seed, 0xE2C])
        self.gen = torch.Generator().manual_seed(seed)

    @property
    def model(self) -> nn.Module:
        """The encoder with its heads."""
        return self._model

    def phase(self, iteration: int, budget: int) -> str:
        """One phase."""
        return "encoder"

    def _batch(self, worlds: NDArray[np.int64], states: NDArray[np.int64]) -> Tensor:
        v = self.rng.integers(self.cfg.image.variants, size=len(states))
        out = torch.empty((len(states), *self.images[0].shape[2:]), dtype=torch.uint8)
        for k in np.unique(worlds):
            rows = np.flatnonzero(worlds == k)
            out[rows] = self.images[k][v[rows], states[rows]]
        return augment(_to_tensor(out).to(self.device), self.gen)

    def update(self, iteration: int, phase: str) -> Update:
        """One batch of pairs through the three losses."""
        r = self.cfg.recipe
        rows = self.pairs[self.rng.integers(len(self.pairs), size=self.cfg.pair_batch)]
        w, s1, s2, y = rows[:, 0], rows[:, 1], rows[:, 2], torch.as_tensor(rows[:, 3], device=self.device)
        x = self._batch(np.concatenate([w, w]), np.concatenate([s1, s2]))
        m = self._model
        phi = m.encoder(x)
        p1, p2 = phi[: len(s1)], phi[len(s1) :]
        logs: dict[str, float] = {}
        loss = phi.new_zeros(())
        if r.recon:
            l_r = F.mse_loss(m.decoder(phi), x)
            loss, logs["l_r"] = loss + r.recon * l_r, float(l_r.detach())
        logits = m.siamese(p1, p2)
        logs["pair_acc"] = float((logits.argmax(1) == y).float().mean())
        if r.siamese:
            l_s = F.cross_entropy(logits, y)
            loss, logs["l_s"] = loss + r.siamese * l_s, float(l_s.detach())
        if r.contrastive:
            l_c = contrastive_loss(p1, p2, y, self.cfg.sf.m1, self.cfg.sf.m2)
            loss, logs["l_c"] = loss + r.contrastive * l_c, float(l_c.detach())
        return Update(loss, logs)

    def config(self) -> dict[str, Any]:
        """The run's definition."""
        return {"model": self.cfg.to_dict(), "seed": self.seed, "stage": "encoder"}

    def state_dict(self) -> dict[str, Any]:
        """Batch RNGs."""
        return {"rng": self.rng.bit_generator.state, "gen": self.gen.get_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        self.rng.bit_generator.state = state["rng"]
        self.gen.set_state(state["gen"])


@torch.no_grad()
def embed(encoder: StateEncoder, images: NDArray[np.uint8] | Tensor, batch: int = 512) -> Tensor:
    """L2-normalised φ of ``(N, H, W, 3)`` uint8 images (the input of the successor features)."""
    encoder.eval()
    dev = next(encoder.parameters()).device
    images = torch.as_tensor(images)
    out = [F.normalize(encoder(_to_tensor(images[k : k + batch]).to(dev)), dim=1) for k in range(0, len(images), batch)]
    return torch.cat(out)


class SuccessorLearner:
    """The successor-feature layers on a frozen encoder (see the module docstring).

    Args:
        cfg: The run's configuration.
        encoder: The trained (frozen) encoder.
        seed: Seeds the network, the samples and the noise.
        device: Where the network trains.
        init: Successor-feature weights to start from (Fig. 4's pre-trained SF layers).
        evaluate: Called as ``evaluate(model)`` every ``eval_every`` updates; its ``osr`` (and
            ``osr_transfer``, another world's) is logged (the learning curves of Fig. 4 / 5).
        eval_every: Updates between those evaluations.
    """

    columns = ("l_sf", "psi_norm", "osr", "osr_transfer")

    def __init__(self, cfg: SFODNavConfig, encoder: StateEncoder, seed: int = 0, device: str = "cpu",
                 init: dict[str, Tensor] | None = None, evaluate: Any = None,
                 eval_every: int = 0) -> None:  # fmt: skip
        self.cfg, self.seed, self.device = cfg, seed, torch.device(device)
        self.sfc = cfg.sf_config
        torch.manual_seed(seed)
        self._model = SuccessorFeatures(cfg.sf.dim, 4, cfg.hidden)
        if init is not None:
            self._model.load_state_dict(init)
        self.target = copy.deepcopy(self._model).requires_grad_(False)
        self.world = layout(cfg.world)
        encoder = encoder.to(self.device)
        images = torch.from_numpy(_images(cfg.world, cfg))  # (V, S, H, W, 3)
        v, s = images.shape[:2]
        self.phi = embed(encoder, images.reshape(v * s, *images.shape[2:])).view(v, s, -1)  # observed
        self.phi_aug = self.phi
        if cfg.recipe.perturb:
            gen = torch.Generator().manual_seed(seed + 1)
            copies = []
            for _ in range(cfg.augment_copies):
                flat = images.reshape(v * s, *images.shape[2:])
                aug = [augment(_to_tensor(flat[k : k + 512]), gen) for k in range(0, len(flat), 512)]
                with torch.no_grad():
                    enc = torch.cat([F.normalize(encoder(a.to(self.device)), dim=1) for a in aug])
                copies.append(enc.view(v, s, -1))
            self.phi_aug = torch.cat(copies)
        self.table = torch.as_tensor(self.world.transitions, device=self.device)
        self.valid = self.table >= 0
        self.rng = torch.Generator().manual_seed(seed + 2)
        self.evaluate, self.eval_every = evaluate, eval_every

    @property
    def model(self) -> nn.Module:
        """The DSFN."""
        return self._model

    def phase(self, iteration: int, budget: int) -> str:
        """One phase."""
        return "sf"

    def _draw(self, n: int, bank: Tensor) -> Tensor:
        return torch.randint(bank.shape[0], (n,), generator=self.rng).to(self.device)

    def _valid_action(self, states: Tensor) -> Tensor:
        """An action drawn uniformly among the valid ones at each state (π̄)."""
        w = self.valid[states].float()
        u = torch.rand(w.shape, generator=self.rng).to(self.device)
        return (u * w).argmax(1)  # the largest uniform draw among the valid actions: uniform over them

    def _inputs(self, states: Tensor, net_input: bool) -> Tensor:
        """φ̃(s) of eq. 8 for the networks' inputs (perturbed variants) or φ(s) of an observed render."""
        if net_input and self.cfg.recipe.perturb:
            phi = self.phi_aug[self._draw(len(states), self.phi_aug), states]
            return phi + self.sfc.sigma * torch.randn(phi.shape, generator=self.rng).to(self.device)
        return self.phi[self._draw(len(states), self.phi), states]

    def update(self, iteration: int, phase: str) -> Update:
        """One batch of eq. 7 targets."""
        if iteration % self.cfg.target_every == 0:
            self.target.load_state_dict(self._model.state_dict())
        b, n, gamma = self.cfg.sf_batch, self.sfc.n_step, self.sfc.gamma
        s0 = torch.randint(self.world.num_states, (b,), generator=self.rng).to(self.device)
        a0 = self._valid_action(s0)
        state, action, cumulants = s0, a0, []
        for _ in range(n):
            cumulants.append((1 - gamma) * self._inputs(state, False))
            state = self.table[state, action]
            action = self._valid_action(state)
        with torch.no_grad():
            nxt = self.target(self._inputs(state, True))
            target = sf_targets(torch.stack(cumulants, 1), policy_average(nxt, self.valid[state]), gamma)
        psi = self._model(self._inputs(s0, True))[torch.arange(b, device=self.device), a0]
        loss = F.mse_loss(psi, target, reduction="none").sum(1).mean()
        logs = {"l_sf": float(loss.detach()), "psi_norm": float(psi.detach().norm(dim=1).mean())}
        if self.evaluate is not None and self.eval_every and (iteration + 1) % self.eval_every == 0:
            result = self.evaluate(self._model)
            logs |= {k: float(result[k]) for k in ("osr", "osr_transfer") if k in result}
        return Update(loss, logs)

    def config(self) -> dict[str, Any]:
        """The run's definition."""
        return {"model": self.cfg.to_dict(), "seed": self.seed, "stage": "sf"}

    def state_dict(self) -> dict[str, Any]:
        """Sample RNG and the target network."""
        return {"rng": self.rng.get_state(), "target": self.target.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        self.rng.set_state(state["rng"])
        self.target.load_state_dict(state["target"])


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

    def save(self, path: str | Path) -> Path:
        """Write ``model.pt`` (what the ``sfodnav`` planner and ``kgnav render`` load)."""
        path = Path(path)
        cfg = self.config
        save_checkpoint(path, {"config": cfg.to_dict(), "encoder": self.encoder.state_dict(),
                               "sf": self.sf.state_dict(), "trained_on": _trained_on(cfg)})  # fmt: skip
        return path


def _trained_on(cfg: SFODNavConfig) -> dict[str, Any]:
    from kgnav.envs.grid_images import FOREST_COLUMNS

    parent = getattr(layout(cfg.world), "parent", None)
    root = parent.name if parent is not None else cfg.world
    return {"world": cfg.world, "image": [cfg.image.height, cfg.image.width],
            "palette": "forest+grassland" if root in FOREST_COLUMNS else "grassland"}  # fmt: skip


def load_sfodnav(run: str | Path, device: str = "cpu") -> SFODNavModel:
    """The model of a run folder (its ``model.pt``) or of a ``model.pt`` file."""
    path = Path(run)
    path = path / "model.pt" if path.is_dir() else path
    state = read_checkpoint(path, what="SF-ODNav model", device=device)
    cfg = SFODNavConfig.from_dict(state["config"])
    encoder = StateEncoder(cfg.image.height, cfg.image.width, cfg.sf.dim, cfg.channels)
    encoder.load_state_dict(state["encoder"])
    sf = SuccessorFeatures(cfg.sf.dim, 4, cfg.hidden)
    sf.load_state_dict(state["sf"])
    return SFODNavModel(cfg, encoder.to(device).eval(), sf.to(device).eval())


def train_sfodnav(
    cfg: SFODNavConfig, out: str | Path, *, encoder_iterations: int = 1500, sf_iterations: int = 3000,
    seed: int = 0, device: str = "cpu", threads: int | None = None, minutes: float | None = None,
    encoder_from: str | Path | None = None, sf_from: str | Path | None = None, evaluate: Any = None,
    eval_every: int = 0, quiet: bool = False,
) -> dict[str, Any]:  # fmt: skip
    """Train the encoder, then the SF layers, into ``out``; write ``out/model.pt``.

    Args:
        cfg: The run.
        out: The run folder (``encoder/``, ``sf/``, ``model.pt``, ``summary.json``).
        encoder_iterations: Encoder updates (0 with ``encoder_from``).
        sf_iterations: Successor-feature updates.
        seed: Seeds everything.
        device: ``"cpu"`` or ``"cuda"``.
        threads: torch threads on CPU.
        minutes: A cap per stage.
        encoder_from: Reuse the encoder of another run (Fig. 4 / 5: a fixed encoder).
        sf_from: Start the SF layers from another run's (Fig. 4: pre-trained SF layers).
        evaluate: Learning-curve evaluation, see :class:`SuccessorLearner`.
        eval_every: Its interval in updates.
        quiet: No progress bars.
    """
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    encoder_model = EncoderModel(cfg)
    summary: dict[str, Any] = {"config": cfg.to_dict(), "seed": seed}
    if encoder_from is not None:
        source = load_sfodnav(encoder_from)
        _check_image(source.config, cfg, encoder_from)
        encoder_model.encoder.load_state_dict(source.encoder.state_dict())
        summary["encoder_from"] = str(encoder_from)
    else:
        learner = EncoderLearner(cfg, seed, device)
        spec = LoopSpec(iterations=encoder_iterations, minutes=minutes, seed=seed, device=device, threads=threads,
                        clip=None, lr=1e-3, weight_decay=1e-4)  # fmt: skip
        summary["encoder"] = train_loop(learner, spec, folder / "encoder", quiet=quiet, desc="sfodnav encoder")
        encoder_model = learner._model
    encoder = encoder_model.encoder.requires_grad_(False).eval()
    init = None
    if sf_from is not None:
        init = load_sfodnav(sf_from).sf.state_dict()
        summary["sf_from"] = str(sf_from)
    sf_learner = SuccessorLearner(cfg, encoder, seed, device, init=init, evaluate=evaluate, eval_every=eval_every)
    sf_spec = LoopSpec(iterations=sf_iterations, minutes=minutes, seed=seed, device=device, threads=threads,
                       clip=10.0, lr=3e-4, weight_decay=0.0)  # fmt: skip
    summary["sf"] = train_loop(sf_learner, sf_spec, folder / "sf", quiet=quiet, desc="sfodnav sf")
    model = SFODNavModel(cfg, encoder.cpu(), sf_learner._model.cpu().eval())
    summary["model"] = str(model.save(folder / "model.pt"))
    (folder / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    return summary


def _check_image(source: SFODNavConfig, cfg: SFODNavConfig, where: str | Path) -> None:
    a, b = (source.image.height, source.image.width), (cfg.image.height, cfg.image.width)
    if a != b:
        raise ConfigError("image size", f"{a[0]}x{a[1]} in {where}, {b[0]}x{b[1]} asked",
                          fix="train with the image size of the encoder you reuse")  # fmt: skip


def check_matches(model: SFODNavModel, world: GridWorld | str, image_shape: Sequence[int], where: str) -> None:
    """Refuse a world or image size a checkpoint was not trained on (``ConfigError`` naming both).

    Regions of the world the successor features learnt (``X2`` of ``env1``) are a world change too: ψ
    encodes the dynamics of the world it was trained on.
    """
    name = world if isinstance(world, str) else world.name
    trained = _trained_on(model.config)
    if name != trained["world"]:
        raise ConfigError("world", f"{name} (the checkpoint {where} was trained on {trained['world']})",
                          fix=f"run on --world {trained['world']}, or train SF layers on {name}")  # fmt: skip
    h, w = int(image_shape[0]), int(image_shape[1])
    if [h, w] != trained["image"]:
        th, tw = trained["image"]
        raise ConfigError("image size", f"{h}x{w} (the checkpoint {where} was trained on {th}x{tw})",
                          fix=f"render {th}x{tw} images (ImageConfig(height={th}, width={tw}))")  # fmt: skip


def evaluate_sfodnav(
    model: SFODNavModel | SuccessorFeatures, world: str, cfg: SFODNavConfig, *, appearance_seed: int = 1000,
    view_seed: int = 0, max_steps: int = 100, encoder: StateEncoder | None = None,
    goals: NDArray[np.int64] | None = None,
) -> dict[str, float]:  # fmt: skip
    """All-pairs OSR / PR / timeout / invalid of a model on ``world`` rendered with ``appearance_seed``.

    Every state is shown in one appearance variant drawn by ``view_seed`` (a state looks the same
    whenever it is visited in a run); ψ of every state and ψ(g, stay) are computed once and every start
    rolls towards every goal (or those of ``goals``) at once (:func:`kgnav.eval.grid_pairs.roll_all`). The
    learned policy acts as it is: an invalid move is a failure (SF-ODNav Sec. V-A).
    """
    from kgnav.eval.grid_pairs import greedy_actions, roll_all

    if isinstance(model, SFODNavModel):
        encoder, sf = model.encoder, model.sf
    else:
        sf = model
    if encoder is None:
        raise ConfigError("encoder", None, fix="give the encoder with bare successor features")
    grid = layout(world)
    phi = state_features(encoder, world, cfg, appearance_seed, view_seed)
    was = sf.training
    sf.eval()
    dev = next(sf.parameters()).device
    with torch.no_grad():
        psi = sf(phi.to(dev)).float()
    sf.train(was)
    return roll_all(grid, greedy_actions(psi, goals), goals, max_steps=max_steps).summary(grid)


def state_features(encoder: StateEncoder, world: str, cfg: SFODNavConfig, appearance_seed: int,
                   view_seed: int = 0) -> Tensor:  # fmt: skip
    """φ of every state of ``world``, each in one appearance variant drawn by ``view_seed``."""
    grid = layout(world)
    images = _images(world, cfg, appearance_seed)
    pick = np.random.default_rng(view_seed).integers(images.shape[0], size=grid.num_states)
    return embed(encoder, images[pick, np.arange(grid.num_states)])
