"""Training SF-ODNav on the shared loop: the encoder (L_R + L_S + L_C), then the successor-feature layers.

Two learners, each run by :func:`kgnav.train.loop.train_loop` into its own folder of the run
(``RUN/encoder``, ``RUN/sf``: each a run folder of :mod:`kgnav.nn.checkpoint`), and the bundle the
``sfodnav`` planner loads (``RUN/weights.safetensors``, then ``RUN/COMPLETE`` once both stages are):

1. :class:`EncoderLearner` (SF-ODNav Sec. III-B): each update draws siamese pairs cut from 200-step random
   walks (:func:`~kgnav.graph.grid_walks.siamese_pairs`; achievable pairs facing the origin's heading,
   ``SFODNavConfig.same_heading``), shows each state in a random appearance variant, augments it (HSV-like
   colour jitter, translation, scaling, rotation: an affine warp) and minimises the variant's weighted sum
   of L_R (MSE of the decoded augmented image against the original render), L_S (siamese cross-entropy)
   and L_C (eq. 4).
2. :class:`SuccessorLearner` (Sec. III-C): the encoder frozen, every state's φ precomputed (each
   appearance variant, plus augmented copies for eq. 8's perturbation, whose inputs are drawn from the
   copies and the observed renders); each update draws states and
   valid actions, follows the uniform random policy π̄ over valid actions (stay included) for n steps
   and regresses ψ(φ̃(s), a) on eq. 7's n-step target against a target network copied every
   ``target_every`` updates, at ``SFODNavConfig.sf_lr`` decayed linearly to ``sf_lr_end`` of it.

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
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor, nn

from kgnav.envs.grid_env import layout
from kgnav.errors import ConfigError
from kgnav.graph.grid_walks import WALK_STEPS, random_walks, siamese_pairs
from kgnav.nn.checkpoint import COMPLETE, claim_run, write_atomic
from kgnav.runs import COMMAND
from kgnav.systems.common import Run, project
from kgnav.systems.sfodnav.encoder import StateEncoder, contrastive_loss
from kgnav.systems.sfodnav.model import (
    VARIANTS,
    EncoderModel,
    SFODNavConfig,
    SFODNavModel,
    augment,
    embed,
    load_sfodnav,
    to_tensor,
    world_images,
)
from kgnav.systems.sfodnav.successor import SuccessorFeatures, policy_average, sf_targets
from kgnav.train.loop import train_loop
from kgnav.train.spec import LoopSpec, Update, announce

if TYPE_CHECKING:
    from .config import Config

__all__ = ["VARIANTS", "EncoderLearner", "SFODNavConfig", "SuccessorLearner", "train", "train_sfodnav"]

CurveEvaluation = Callable[[SuccessorFeatures], dict[str, float]]
"""A learning-curve evaluation: the successor features in training, to ``{"osr": ..., "osr_transfer": ...}``
(:func:`kgnav.systems.sfodnav.evaluate.curve_evaluation` builds one; the caller passes it in because scoring rollouts
live above training)."""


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
            self.images.append(torch.from_numpy(world_images(name, cfg)))
            walks = random_walks(world, WALK_STEPS, stay=False, seed=seed * 1000 + k)
            dist = world.step_distances if cfg.drop_near is not None else None
            s1, s2, y = siamese_pairs(walks, drop_near=cfg.drop_near, distances=dist)
            if cfg.same_heading:  # achievable pairs facing the origin's way (see SFODNavConfig.same_heading)
                keep = (y == 1) | (s1 % 4 == s2 % 4)
                s1, s2, y = s1[keep], s2[keep], y[keep]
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

    def _batch(self, worlds: NDArray[np.int64], states: NDArray[np.int64]) -> tuple[Tensor, Tensor]:
        """The renders of ``states`` (each in a drawn appearance variant) and their augmented copies."""
        v = self.rng.integers(self.cfg.image.variants, size=len(states))
        out = torch.empty((len(states), *self.images[0].shape[2:]), dtype=torch.uint8)
        for k in np.unique(worlds):
            rows = np.flatnonzero(worlds == k)
            out[rows] = self.images[k][v[rows], states[rows]]
        original = to_tensor(out).to(self.device)
        return original, augment(original, self.gen)

    def update(self, iteration: int, phase: str) -> Update:
        """One batch of pairs through the three losses."""
        r = self.cfg.recipe
        rows = self.pairs[self.rng.integers(len(self.pairs), size=self.cfg.pair_batch)]
        w, s1, s2, y = rows[:, 0], rows[:, 1], rows[:, 2], torch.as_tensor(rows[:, 3], device=self.device)
        original, x = self._batch(np.concatenate([w, w]), np.concatenate([s1, s2]))
        m = self._model
        phi = m.encoder(x)
        p1, p2 = phi[: len(s1)], phi[len(s1) :]
        logs: dict[str, float] = {}
        loss = phi.new_zeros(())
        if r.recon:  # L_R: from the augmented image's φ back to the original image (SF-ODNav Sec. III-B)
            l_r = F.mse_loss(m.decoder(phi), original)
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

    def __init__(
        self,
        cfg: SFODNavConfig,
        encoder: StateEncoder,
        seed: int = 0,
        device: str = "cpu",
        init: dict[str, Tensor] | None = None,
        evaluate: CurveEvaluation | None = None,
        eval_every: int = 0,
    ) -> None:
        self.cfg, self.seed, self.device = cfg, seed, torch.device(device)
        self.sfc = cfg.sf_config
        torch.manual_seed(seed)
        self._model = SuccessorFeatures(cfg.sf.dim, 4, cfg.hidden)
        if init is not None:
            self._model.load_state_dict(init)
        self.target = copy.deepcopy(self._model).requires_grad_(False)
        self.world = layout(cfg.world)
        encoder = encoder.to(self.device)
        self.encoder = encoder
        images = torch.from_numpy(world_images(cfg.world, cfg))  # (V, S, H, W, 3)
        v, s = images.shape[:2]
        flat = images.reshape(v * s, *images.shape[2:])
        self.phi = embed(encoder, flat).view(v, s, -1)  # observed
        self.phi_aug = self.phi
        if cfg.recipe.perturb:
            gen = torch.Generator().manual_seed(seed + 1)
            copies = [
                embed(encoder, flat, transform=lambda x: augment(x, gen)).view(v, s, -1)
                for _ in range(cfg.augment_copies)
            ]
            self.phi_aug = torch.cat([self.phi, *copies])  # the observed renders are one of the draws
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

    def snapshot_state(self) -> dict[str, Tensor]:
        """A snapshot is the planner's whole bundle (the frozen encoder and these SF layers), so it loads."""
        return {
            **{f"encoder.{k}": v for k, v in self.encoder.state_dict().items()},
            **{f"sf.{k}": v for k, v in self._model.state_dict().items()},
        }

    def state_dict(self) -> dict[str, Any]:
        """Sample RNG and the target network."""
        return {"rng": self.rng.get_state(), "target": self.target.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`."""
        self.rng.set_state(state["rng"])
        self.target.load_state_dict(state["target"])


def train_sfodnav(
    cfg: SFODNavConfig,
    out: str | Path,
    *,
    encoder_iterations: int = 1500,
    sf_iterations: int = 3000,
    seed: int = 0,
    device: str = "cpu",
    threads: int | None = None,
    minutes: float | None = None,
    encoder_from: str | Path | None = None,
    sf_from: str | Path | None = None,
    evaluate: CurveEvaluation | None = None,
    eval_every: int = 0,
    quiet: bool = False,
    extend: bool = False,
    snapshot_every: int | None = None,
) -> dict[str, Any]:
    """Train the encoder, then the SF layers, into ``out``; write ``out/weights.safetensors``.

    Args:
        cfg: The run.
        out: The run folder (``encoder/``, ``sf/``, ``weights.safetensors``, ``summary.json``, ``COMPLETE``).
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
        extend: Resume with a larger budget than the run's (see :class:`~kgnav.train.spec.LoopSpec`).
        snapshot_every: Keep the SF stage's weights every that many updates (its ``snapshots/``).
    """
    folder = claim_run(out, "sfodnav")
    folder.mkdir(parents=True, exist_ok=True)
    recorded = {"system": "sfodnav", "config": cfg.to_dict(), "seed": seed, "command": COMMAND.get()}
    text = json.dumps(recorded, indent=2, default=str).encode()
    write_atomic(folder / "config.json", lambda fh: fh.write(text))  # the run's own; each stage has one too
    (folder / COMPLETE).unlink(missing_ok=True)
    summary: dict[str, Any] = {"config": cfg.to_dict(), "seed": seed}
    if encoder_from is not None:
        source = load_sfodnav(encoder_from)
        _check_image(source.config, cfg, encoder_from)
        encoder = source.encoder
        summary["encoder_from"] = str(encoder_from)
    else:
        announce("sfodnav encoder", f"rendering {cfg.world} in {cfg.image.variants} appearance variants", quiet)
        learner = EncoderLearner(cfg, seed, device)
        spec = LoopSpec(
            iterations=encoder_iterations,
            minutes=minutes,
            extend=extend,
            seed=seed,
            device=device,
            threads=threads,
            clip=None,
            lr=1e-3,
            weight_decay=1e-4,
        )
        summary["encoder"] = train_loop(
            learner, spec, folder / "encoder", quiet=quiet, desc="sfodnav encoder", system="sfodnav"
        )
        encoder = learner._model.encoder
    encoder = encoder.requires_grad_(False).eval()
    init = None
    if sf_from is not None:
        init = load_sfodnav(sf_from).sf.state_dict()
        summary["sf_from"] = str(sf_from)
    copies = f" and {cfg.augment_copies} augmented copies" if cfg.recipe.perturb else ""
    announce("sfodnav sf", f"encoding every state of {cfg.world}: φ of each appearance variant{copies}", quiet)
    sf_learner = SuccessorLearner(cfg, encoder, seed, device, init=init, evaluate=evaluate, eval_every=eval_every)
    sf_spec = LoopSpec(
        iterations=sf_iterations,
        minutes=minutes,
        extend=extend,
        snapshot_every=snapshot_every,
        seed=seed,
        device=device,
        threads=threads,
        clip=10.0,
        lr=cfg.sf_lr,
        lr_end=cfg.sf_lr_end,
        weight_decay=0.0,
    )
    summary["sf"] = train_loop(sf_learner, sf_spec, folder / "sf", quiet=quiet, desc="sfodnav sf", system="sfodnav")
    model = SFODNavModel(cfg, encoder.cpu(), sf_learner._model.cpu().eval())
    complete = summary["sf"]["complete"] and (encoder_from is not None or summary["encoder"]["complete"])
    summary["model"] = str(model.save(folder, complete=complete))
    (folder / "summary.json").write_text(json.dumps(summary, indent=1, default=str))
    return summary


def _check_image(source: SFODNavConfig, cfg: SFODNavConfig, where: str | Path) -> None:
    a, b = (source.image.height, source.image.width), (cfg.image.height, cfg.image.width)
    if a != b:
        raise ConfigError(
            "image size",
            f"{a[0]}x{a[1]} in {where}, {b[0]}x{b[1]} asked",
            fix="train with the image size of the encoder you reuse",
        )


def train(config: Config, out: str | Path) -> Run:
    """Train (or resume) both stages into ``out``; then score every pair on ``config.eval``'s splits.

    Each split is written to ``OUT/eval_<split>.json``: ``train`` renders with the training appearance seed,
    ``held-out`` with ``config.eval_appearance`` (the tables' split); beside the network's OSR, the
    ceiling its encoder allows (:func:`~kgnav.systems.sfodnav.evaluate.feature_ceiling`).
    """
    from kgnav.systems.sfodnav.evaluate import evaluate_sfodnav, feature_ceiling
    from kgnav.systems.sfodnav.model import SFODNavConfig, load_sfodnav

    cfg = project(config, SFODNavConfig)
    options = config.loop_options()
    options["sf_iterations"] = options.pop("iterations")
    summary = train_sfodnav(
        cfg,
        out,
        encoder_iterations=config.encoder_iterations,
        encoder_from=config.encoder_from,
        sf_from=config.sf_from,
        **options,
    )
    run = Run(Path(out), summary)
    if config.eval:
        model = load_sfodnav(out, allow_partial=not run.complete)
        seeds = {"train": cfg.appearance_seed, "held-out": config.eval_appearance}
        for split in config.eval:
            announce("sfodnav", f"scoring every pair of {config.world} on the {split} renders", config.quiet)
            result = evaluate_sfodnav(model, config.world, cfg, appearance_seed=seeds[split])
            result |= feature_ceiling(model, config.world, appearance_seed=seeds[split])
            write_atomic(Path(out) / f"eval_{split}.json", partial(_write_json, result))
            run.evaluation[split] = result
    return run


def _write_json(value: Any, fh: IO[bytes]) -> None:
    fh.write(json.dumps(value, indent=1).encode())
