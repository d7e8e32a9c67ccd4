"""Online "correct me only when I am wrong" learning: warm-started GP updates over a stream of scenes.

A session walks a stream of scenes. On each the model picks its best candidate by
``OnlineConfig.stream_selection`` (test scores choose by the GP's own ``selection``); the simulated expert
accepts it when it matches one of the scene's positive labels (the rectangle metric). When it does
not, the chosen grasp becomes a negative label and the expert gives a right grasp as a positive
label: one of the scene's positive rectangles, drawn at random (Cornell's positives are unranked),
or with ``OnlineConfig.expert_positive="candidate"`` one of the scene's candidates that the metric
accepts, as a person picks one in the labelling view (``lgps_jax.labeling``). Rectangles are the
default, measured a little better and steadier (Cornell, 5 replicates, CPU VAE, end of stream: corrections
64.8 +- 5.9 % vs 62.4 +- 13.0 % with candidates; a metric-accepted candidate can be a borderline
grasp). With ``OnlineConfig.active`` the model also asks about one more candidate per scene, the
one of largest BALD, and the expert labels it by the same metric. Whenever labels were added the
classifier is *refit warm* (the optimisation continues from the previous parameters for
``refit_steps`` Adam steps) and the test score is measured. The whole session is one ``jax.lax.scan`` inside
``jax.jit`` (``jax.vmap`` over replicates), working on precomputed codes.

Warm start without a rebuild: label ``i`` always owns inducing slot ``i`` (``capacity <=
num_inducing``; empty slots parked far away by ``gp.parked_slots``), so the model stays the exact GP
on its labels. Because new labels take slots after the old ones, the Cholesky factor of the old
slots' ``K_zz`` block is unchanged and the whitened ``q(v)`` of the old slots still means the same
``q(u)``; the new slots start at the prior, i.e. the previous posterior extended by the prior's
conditional. ``tests/test_online.py`` checks that the warm update equals a refit from scratch.

Acquisition: BALD (Houlsby et al. 2011), the mutual information between the label and the latent
function, in its closed form for a probit likelihood. Predictive entropy is largest wherever the
probability is near 1/2, also where the GP is *confident* that the answer is a coin flip (Cornell
labels near-identical grasps both ways); BALD subtracts that expected aleatoric entropy and asks
only where a label would change the model. Ties, as before the first label, where every candidate
is as uncertain as the next, are broken at random (:func:`query_choice`).
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import Literal

import equinox as eqx
import gpjax as gpx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from lgps_jax import gp
from lgps_jax.choices import check_choices
from lgps_jax.geometry import DEFAULT_HEIGHT
from lgps_jax.metrics import rectangle_match
from lgps_jax.select import choose
from lgps_jax.sweep import SweepProblem

# sqrt(pi ln 2 / 2): the Gaussian approximation of the binary entropy of a probit (Houlsby et al.).
_BALD_C = float(np.sqrt(np.pi * np.log(2.0) / 2.0))


@dataclasses.dataclass(frozen=True)
class OnlineConfig:
    """An online session (hashable: static under jit).

    Attributes:
      gp: the classifier; ``gp.num_inducing`` must be at least the label capacity.
      refit_steps: Adam steps of each warm-started update.
      active: also ask about the most uncertain (BALD) candidate of each scene.
      expert_positive: what a correction adds as the positive: ``"label"``, one of the scene's
        positive rectangles, or ``"candidate"``, one of its candidates that the metric accepts (a
        scene without one falls back to a rectangle).
      stream_selection: the rule (``gp.SELECTION_RULES``) by which the robot picks the grasp it
        executes on a stream scene, and so which of its mistakes are corrected. Test scores choose by
        ``gp.selection``, the rule a fitted model is deployed with.
    """

    # Kernel hyperparameters fixed at the heuristic start: the labels of a session are a biased
    # sample (its own mistakes as negatives), on which an ELBO-learned lengthscale collapses.
    # Cornell, 5 replicates, CPU VAE: corrections end at 47.2 +- 21.4 % (learned) vs 64.8 +- 5.9 % (fixed).
    gp: gp.GPConfig = gp.GPConfig(hyperparameters="fixed")
    refit_steps: int = 100
    active: bool = False
    expert_positive: Literal["label", "candidate"] = "label"
    # Explore while learning: the highest probability (the paper's rule) executes candidates that
    # the lower bound passes over as uncertain, so corrections land where the model is unsure.
    # 5 replicates against "lcb": Cornell 75.2 vs 68.8 % after 8 labels; simulated set 82.1 vs
    # 77.1 % after 6 (experiments/RESULTS.md, online section, for the end of the stream).
    stream_selection: gp.Selection = "probability"

    def __post_init__(self):
        check_choices(self)  # here, not where used: an unknown expert_positive would act as "label"


def _inducing(codes, labels_mask, num_inducing: int):
    """Inducing inputs ``(M, D)``: label ``i`` in slot ``i``, padding and empty slots parked far away."""
    n, d = codes.shape
    if n > num_inducing:
        raise ValueError(f"online: {n} label slots for {num_inducing} inducing points; expected capacity <= "
                         "GPConfig.num_inducing (the online model is the exact GP on its labels)")
    far = gp.parked_slots(num_inducing, d, codes.dtype)
    return far.at[:n].set(jnp.where(labels_mask[:, None], codes, far[:n]))


def prior_model(codes, labels_mask, config: gp.GPConfig = gp.GPConfig()) -> gp.PreferenceGP:
    """The untrained classifier a from-scratch fit starts from: slot ``i`` = label ``i``, kernel from
    ``gp.heuristic_kernel`` of the masked-in codes ``(N, D)``, ``q(v)`` at the prior."""
    codes = jnp.asarray(codes, jnp.float32)
    labels_mask = jnp.asarray(labels_mask, bool)
    prior = gpx.gps.Prior(mean_function=gpx.mean_functions.Zero(),
                          kernel=gp.heuristic_kernel(codes, labels_mask, config), jitter=config.jitter)
    q = gpx.variational_families.WhitenedVariationalGaussian(
        model=prior * gpx.likelihoods.Bernoulli(),
        inducing_inputs=_inducing(codes, labels_mask, config.num_inducing))
    return gp.PreferenceGP(q=q, positives=jnp.zeros((), jnp.int32))


@partial(jax.jit, static_argnames="config")
def refit(model: gp.PreferenceGP, codes, labels, labels_mask, config: gp.GPConfig = gp.GPConfig(),
          steps: int = 60) -> gp.PreferenceGP:
    """Continues fitting ``model`` on padded labels for ``steps`` Adam steps (a fresh Adam state).

    Args:
      model: the previous classifier (from :func:`prior_model` or an earlier :func:`refit`), on the
        same slot layout: label ``i`` of ``codes (N, D)`` is slot ``i``.
      labels: ``(N,)`` 1 positive / 0 negative; ``labels_mask (N,)`` False on empty slots.

    A fit from scratch is ``refit(prior_model(codes, mask, config), codes, labels, mask, config, config.steps)``.
    """
    codes = jnp.asarray(codes, jnp.float32)
    labels = jnp.asarray(labels, jnp.float32)
    labels_mask = jnp.asarray(labels_mask, bool)
    q0 = eqx.tree_at(lambda q: q.inducing_inputs.value, model.q, _inducing(codes, labels_mask, config.num_inducing))
    params, static = eqx.partition(q0, eqx.is_inexact_array)
    optimizer = optax.adam(config.learning_rate)

    def loss(p):
        return gp.negative_elbo(eqx.combine(p, static), codes, labels, labels_mask, config)

    def step(_, carry):
        p, state = carry
        grads = jax.grad(loss)(p)
        # Inducing inputs are the labels themselves (exact GP); with no label the prior stays as it is.
        grads = eqx.tree_at(lambda q: q.inducing_inputs.value, grads, replace_fn=jnp.zeros_like)
        grads = gp.frozen_kernel_gradients(grads, config)
        grads = jax.tree.map(lambda g: jnp.where(labels_mask.any(), g, 0.0), grads)
        updates, state = optimizer.update(grads, state, p)
        return optax.apply_updates(p, updates), state

    # A traced trip count: one compiled refit serves every number of steps.
    params, _ = jax.lax.fori_loop(0, steps, step, (params, optimizer.init(params)))
    return gp.PreferenceGP(q=eqx.combine(params, static), positives=gp.positive_count(labels, labels_mask))


def bald(latent_mean, latent_variance):
    """BALD ``(M,)`` of a probit GP classifier from its latent moments ``(M,)`` (nats, >= 0)."""
    def entropy(p):
        p = jnp.clip(p, 1e-7, 1 - 1e-7)
        return -p * jnp.log(p) - (1 - p) * jnp.log1p(-p)

    prob = jax.scipy.stats.norm.cdf(latent_mean / jnp.sqrt(1.0 + latent_variance))
    c2 = _BALD_C**2
    expected = _BALD_C / jnp.sqrt(latent_variance + c2) * jnp.exp(-latent_mean**2 / (2 * (latent_variance + c2)))
    return jnp.maximum(entropy(prob) - np.log(2.0) * expected, 0.0)


@dataclasses.dataclass(frozen=True)
class OnlineProblem:
    """Every scene's precomputed arrays (S scenes, C candidates, K positives, D latent dims).

    Attributes:
      cand_codes, cand_poses, cand_mask: ``(S, C, D)``, ``(S, C, 3)``, ``(S, C)``.
      positives, positives_mask: ``(S, K, 5)``, ``(S, K)`` the expert's positive labels.
      positive_codes: ``(S, K, D)`` their codes (what a correction adds).
    """

    cand_codes: np.ndarray
    cand_poses: np.ndarray
    cand_mask: np.ndarray
    positives: np.ndarray
    positives_mask: np.ndarray
    positive_codes: np.ndarray

    @classmethod
    def from_sweep(cls, problem: SweepProblem) -> "OnlineProblem":
        """The same scenes as an offline sweep's problem (its label codes hold the positives' codes)."""
        s, k = problem.positives_mask.shape
        codes = np.zeros((s, k, problem.label_codes.shape[1]), np.float32)
        for i in range(s):
            # label_pool lists each scene's positives first, in Scene.positives order.
            rows = np.nonzero((problem.label_scene == i) & (problem.label_y > 0.5))[0]
            if len(rows) != problem.positives_mask[i].sum():
                raise ValueError(f"OnlineProblem.from_sweep: scene {i} has {problem.positives_mask[i].sum()} "
                                 f"positives but {len(rows)} positive label codes")
            codes[i, : len(rows)] = problem.label_codes[rows]
        return cls(cand_codes=problem.cand_codes, cand_poses=problem.cand_poses, cand_mask=problem.cand_mask,
                   positives=problem.positives, positives_mask=problem.positives_mask, positive_codes=codes)


@dataclasses.dataclass(frozen=True)
class SessionTrace:
    """What a session recorded: index 0 is before any label, index ``t + 1`` after stream scene ``t``.

    Attributes (leading ``(R,)`` when several replicates ran):
      n_labels: ``(S + 1,)`` labels the expert gave so far (corrections count 2, a query 1).
      corrections: ``(S + 1,)`` wrong selections corrected so far.
      test_score: ``(S + 1,)`` fraction of the test scenes the current model gets right.
      accepted: ``(S,)`` whether the selection on each stream scene was right.
      label_codes, label_y, label_mask: ``(3S, D)``, ``(3S,)``, ``(3S,)`` the labels given, in order.
    """

    n_labels: np.ndarray
    corrections: np.ndarray
    test_score: np.ndarray
    accepted: np.ndarray
    label_codes: np.ndarray
    label_y: np.ndarray
    label_mask: np.ndarray


def _arrays(problem: OnlineProblem) -> dict:
    return {f.name: jnp.asarray(getattr(problem, f.name)) for f in dataclasses.fields(OnlineProblem)}


def _openings(classifier, codes, labels, openings, mask, config: gp.GPConfig):
    return gp.fit_opening(codes, openings, mask & (labels > 0.5), classifier.q.model.prior.kernel, config)


def _test_score(classifier, opening, p, tests, key, config: gp.GPConfig):
    """Fraction of the test scenes ``tests (T,)`` whose chosen grasp matches a positive."""
    t, c, d = tests.shape[0], p["cand_codes"].shape[1], p["cand_codes"].shape[2]
    codes = p["cand_codes"][tests].reshape(t * c, d)
    scores = gp.selection_scores(classifier, codes, config).reshape(t, c)
    widths = gp.predict_opening(opening, codes).reshape(t, c)
    choice = jax.vmap(choose)(scores, p["cand_mask"][tests], jax.random.split(key, t))
    rows = jnp.arange(t)
    grasps = jnp.concatenate([p["cand_poses"][tests][rows, choice], widths[rows, choice][:, None],
                              jnp.full((t, 1), DEFAULT_HEIGHT)], axis=1)
    return jnp.mean(jax.vmap(rectangle_match)(grasps, p["positives"][tests], p["positives_mask"][tests]))


def stream_choice(prob, mean, variance, positives, valid, key, config: OnlineConfig) -> jax.Array:
    """Index of the candidate executed on a stream scene: the best of ``valid (M,)`` by
    ``config.stream_selection`` over ``gp.predict``'s ``(M,)`` outputs of a model fitted on
    ``positives`` positive codes (``gp.PreferenceGP.positives``), ties at random."""
    rule = dataclasses.replace(config.gp, selection=config.stream_selection)
    return choose(gp.selection_key(prob, mean, variance, positives, rule), valid, key)


def query_choice(mean, variance, valid, key) -> jax.Array:
    """Index of the candidate an active session asks about: the valid one of ``valid (M,)`` of
    highest :func:`bald` from the latent moments ``(M,)``, ties at random (before the first label
    every candidate is as uncertain as the next, and the generator's order is no preference)."""
    return choose(bald(mean, variance), valid, key)


def _session(p, stream, tests, key, modes, config: OnlineConfig):
    """One session over ``stream (S,)`` scene indices (-1 = skip), scored on ``tests (T,)``.

    ``modes`` holds ``config.active`` and ``config.expert_positive == "candidate"`` as bool arrays
    (:func:`run_sessions`), which ``config`` leaves at their defaults.
    """
    cap = 3 * stream.shape[0]  # at most a correction (2) and a query (1) per scene
    d = p["cand_codes"].shape[-1]
    gcfg = config.gp
    buf = {"codes": jnp.zeros((cap, d)), "y": jnp.zeros(cap), "open": jnp.zeros(cap), "mask": jnp.zeros(cap, bool)}
    model = prior_model(buf["codes"], buf["mask"], gcfg)
    opening = _openings(model, buf["codes"], buf["y"], buf["open"], buf["mask"], gcfg)
    key, k0 = jax.random.split(key)
    score0 = _test_score(model, opening, p, tests, k0, gcfg)

    def push(buf, count, add, code, y, width):
        i = jnp.where(add, count, cap)  # index cap is out of bounds: the scatter drops the write
        return ({"codes": buf["codes"].at[i].set(code, mode="drop"), "y": buf["y"].at[i].set(y, mode="drop"),
                 "open": buf["open"].at[i].set(width, mode="drop"), "mask": buf["mask"].at[i].set(True, mode="drop")},
                count + add.astype(count.dtype))

    def step(carry, inputs):
        model, opening, score, buf, count, corrections = carry
        scene, k = inputs
        k_choose, k_pos, k_test = jax.random.split(k, 3)
        s = jnp.maximum(scene, 0)
        valid = p["cand_mask"][s]
        live = (scene >= 0) & valid.any()
        codes = p["cand_codes"][s]
        prob, mean, var = gp.predict(model, codes)
        widths = gp.predict_opening(opening, codes)
        grasps = jnp.concatenate([p["cand_poses"][s], widths[:, None], jnp.full((codes.shape[0], 1), DEFAULT_HEIGHT)], 1)
        right = jax.vmap(rectangle_match, in_axes=(0, None, None))(grasps, p["positives"][s], p["positives_mask"][s])
        index = stream_choice(prob, mean, var, model.positives, valid, k_choose, config)
        wrong = live & ~right[index]
        before = count
        buf, count = push(buf, count, wrong, codes[index], 0.0, widths[index])
        k_rect, k_cand = jax.random.split(k_pos)
        pos = jax.random.categorical(k_rect, jnp.where(p["positives_mask"][s], 0.0, -jnp.inf))
        pos_code, pos_width = p["positive_codes"][s, pos], p["positives"][s, pos, 3]
        shown = right & valid & modes["candidate_positive"]
        c = jax.random.categorical(k_cand, jnp.where(shown, 0.0, -jnp.inf))
        # Its opening: the nearest positive rectangle's (the expert sets the jaws as labelled).
        gap = jnp.sum(jnp.square(p["positives"][s, :, :2] - p["cand_poses"][s, c, :2]), -1)
        width = p["positives"][s, jnp.argmin(jnp.where(p["positives_mask"][s], gap, jnp.inf)), 3]
        pos_code = jnp.where(shown.any(), codes[c], pos_code)
        pos_width = jnp.where(shown.any(), width, pos_width)
        buf, count = push(buf, count, wrong & p["positives_mask"][s].any(), pos_code, 1.0, pos_width)
        ask_valid = valid & (jnp.arange(codes.shape[0]) != index)
        # Its own key, folded in, so the draws of the other modes stay what they were.
        ask = query_choice(mean, var, ask_valid, jax.random.fold_in(k, 1))
        buf, count = push(buf, count, modes["active"] & live & ask_valid.any(), codes[ask], right[ask].astype(jnp.float32),
                          widths[ask])

        def update(model):
            model = refit(model, buf["codes"], buf["y"], buf["mask"], gcfg, config.refit_steps)
            opening = _openings(model, buf["codes"], buf["y"], buf["open"], buf["mask"], gcfg)
            return model, opening, _test_score(model, opening, p, tests, k_test, gcfg)

        # No new label (an accepted grasp, no query): the model, and so its score, stay as they were.
        model, opening, score = jax.lax.cond(count > before, update, lambda m: (m, opening, score), model)
        corrections = corrections + wrong.astype(corrections.dtype)
        return (model, opening, score, buf, count, corrections), (count, corrections, score, live & ~wrong)

    init = (model, opening, score0, buf, jnp.asarray(0), jnp.asarray(0))
    final, (counts, corrections, scores, accepted) = jax.lax.scan(
        step, init, (stream, jax.random.split(key, stream.shape[0])))
    zero = jnp.zeros((1,), counts.dtype)
    return (jnp.concatenate([zero, counts]), jnp.concatenate([zero, corrections]),
            jnp.concatenate([score0[None], scores]), accepted, final[3]["codes"], final[3]["y"], final[3]["mask"])


@partial(jax.jit, static_argnames="config")
def _sessions(arrays, streams, tests, keys, modes, config: OnlineConfig):
    return jax.vmap(partial(_session, arrays, config=config), in_axes=(0, 0, 0, None))(streams, tests, keys, modes)


def run_sessions(problem: OnlineProblem, streams, tests, config: OnlineConfig = OnlineConfig(),
                 seed: int = 0) -> SessionTrace:
    """Runs R sessions at once (one compiled, vmapped call).

    Args:
      streams: ``(R, S)`` scene indices in the order the expert sees them (-1 pads a shorter stream).
      tests: ``(R, T)`` each replicate's test scenes (never in its stream).
    """
    streams, tests = np.asarray(streams, np.int32), np.asarray(tests, np.int32)
    if streams.ndim != 2 or tests.ndim != 2 or len(streams) != len(tests):
        raise ValueError(f"run_sessions: streams {streams.shape} and tests {tests.shape}; expected (R, S) and (R, T)")
    n = problem.cand_codes.shape[0]
    for name, a in (("streams", streams), ("tests", tests)):
        if a.size and (a.max() >= n or a.min() < (-1 if name == "streams" else 0)):
            raise ValueError(f"run_sessions: {name} hold scene index {a.min()}..{a.max()}; expected 0..{n - 1}")
    if 3 * streams.shape[1] > config.gp.num_inducing:
        raise ValueError(f"run_sessions: a stream of {streams.shape[1]} scenes needs {3 * streams.shape[1]} label "
                         f"slots but GPConfig.num_inducing = {config.gp.num_inducing}; raise it")
    keys = jax.random.split(jax.random.key(seed), len(streams))
    # The active queries and the kind of positive travel as arrays: every mode shares one compiled
    # session (each is a few cheap selects; a compile of a session is ~10 s on a CPU).
    modes = {"active": jnp.asarray(config.active), "candidate_positive": jnp.asarray(config.expert_positive == "candidate")}
    out = _sessions(_arrays(problem), jnp.asarray(streams), jnp.asarray(tests), keys, modes,
                    dataclasses.replace(config, active=False, expert_positive="label"))
    return SessionTrace(*(np.asarray(x) for x in out))
