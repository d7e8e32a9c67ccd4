"""Preference GPs on latent codes: the SVGP classifier that scores candidates and the opening regressor.

Classifier: a sparse variational GP (Hensman et al. 2015) with a Bernoulli (probit) likelihood,
built from gpjax's pieces (RBF or Matern kernel with the matrix-product engine of
:mod:`lgps_jax.kernels`, ``WhitenedVariationalGaussian``, the likelihood's Gauss-Hermite
expected log-likelihood and the closed-form whitened KL) and fitted with optax inside ``jax.jit``.
The number of inducing points ``M`` is static; the labels come padded to a fixed length ``N`` with
a boolean mask, so one compiled fit serves every label budget and ``jax.vmap`` runs a whole sweep
of budgets x replicates in one call:

* the ELBO's data term sums only over masked-in labels;
* inducing points start at the labels themselves (a random order of the valid ones), so with
  ``n <= M`` labels the model is the full GP with inducing points = training points (the paper's
  "a standard GP works under ~500 labels"), and with ``n > M`` it is a true SVGP whose inducing
  inputs are learned;
* unused inducing slots are parked far away (:func:`parked_slots`) where the kernel is exactly 0 against every
  code: their block of ``K_zz`` decouples, their whitened ``q(v)`` stays at the prior with zero
  gradient, and the fit equals the unpadded one (``tests/test_gp.py`` checks it).

Opening regressor: a GP regression on the positive labels' log openings (prior mean = their mean, or
a configured default without positives), sharing the classifier's learned kernel, solved in closed
form with the same masking (subset of regressors on M of the positives: exact up to M of them).

Every matrix product of both runs at full float32 on every backend (:func:`_float32_products`), so
a GPU fits and scores as a CPU does.
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from functools import partial, wraps
from typing import Literal

import equinox as eqx
import gpjax as gpx
import jax
import jax.numpy as jnp
import jax.scipy as jsp
import optax
from gpjax.kernels.computations import DenseKernelComputation
from gpjax.linalg import stabilised_cholesky
from gpjax.parameters import val

from lgps_jax.choices import check_choices
from lgps_jax.kernels import MatmulDistances

# Inducing slots without a label sit this far from the origin (latent codes are O(1)): the ARD
# kernel between them and any code underflows to exactly 0 for every lengthscale below ~100.
_FAR = 1e4


def _float32_products(fn):
    """``fn`` traced with every matrix product at full float32, its gradient's and gpjax's included.

    GPUs multiply float32 matrices in TF32 (a 10-bit mantissa) unless asked otherwise, and a GP's
    variances are small differences of O(1) terms: the quadratic moments' C, O(1 / jitter) terms
    that cancel to O(1), lost 12 points of the Cornell sweep on an H100 in TF32. gpjax's own code
    takes no precision argument, so the whole trace asks for it. A CPU multiplies float32 in full
    either way: its results are the same bit for bit.
    """

    @wraps(fn)
    def traced(*args, **kwargs):
        with jax.default_matmul_precision("highest"):
            return fn(*args, **kwargs)

    return traced


Selection = Literal["lcb", "probability"]
SELECTION_RULES = typing.get_args(Selection)


@dataclasses.dataclass(frozen=True)
class GPConfig:
    """The preference GP (hashable: static under jit).

    Attributes:
      kernel: ``"rbf"`` or ``"matern52"``.
      hyperparameters: ``"shared"`` learns one lengthscale for all latent dimensions and the
        variance; ``"ard"`` one lengthscale per dimension; ``"fixed"`` learns none (the kernel
        stays at ``lengthscale`` x the labels' mean distance and ``variance``). With the paper's
        10-80 labels, 32 ARD lengthscales overfit the ELBO
        (``experiments/results/cpu_vae/cornell_sweep_ard.json``); on the biased labels of an online
        session even one learned lengthscale collapses (``lgps_jax.online``).
      kernel_engine: how kernel matrices are computed: ``"matmul"`` from scaled squared distances
        (:mod:`lgps_jax.kernels`, ~4x faster ELBO gradients on CPU) or ``"pairwise"``, gpjax's
        double-vmap ``DenseKernelComputation`` (the reference, kept for the benchmark).
      elbo_predictive: how a fit's ELBO gets the marginals q(f(x)) of the labels' codes:
        ``"gpjax"``, the family's own predictive (a triangular solve of the wide cross-covariance
        L^-1 K_zx), or ``"quadratic"``, :func:`quadratic_moments` (the same moments without that
        solve; the ELBO agrees to float32 rounding; the Cornell sweep's fits run 1.3x faster
        vmapped and 1.5x looped on the 2-core CPU, and 1.9x faster vmapped on an H100,
        ``experiments/RESULTS.md``, label-budget sweep).
        Every committed result uses ``"gpjax"``; scoring candidates (:func:`predict`) always does.
      num_inducing: M; budgets up to M codes are exact (inducing = training points). 256: on the
        Cornell every-budget sweeps of split seeds 5, 10 and 15 (15 replicates, not the README's),
        from 110 labels on, 256 points gained 558 choices and lost 307 against 128 (512: 782 / 378)
        at 1.5-2.2x the CPU time of 128 (512: 3.7x); on the README's splits 169 / 119
        (``experiments/results/inducing512/``, ``experiments/RESULTS.md``).
      batch_size: codes per ELBO step. ``None``: every code, the exact ELBO. ``B``: with more than
        ``B`` labeled codes each step sums the data term over ``B`` of them, scaled to all (Hensman
        et al. 2015's stochastic estimate, unbiased), taking consecutive windows of one random order
        of the codes so that every code counts alike; with at most ``B`` it is the exact ELBO.
        Meant for pools far larger than Cornell folder 01's, where a step must not grow with the
        pool. On folder 01 at ``B = 512`` the every-budget sweep ran 4.4x faster on an H100 but
        gained 128 choices and lost 197 against the exact fits (``experiments/results/minibatch/``).
      steps, learning_rate: Adam iterations and step size of the ELBO fit.
      lengthscale: initial lengthscale, as a multiple of the labels' mean pairwise distance.
      variance: initial kernel variance.
      jitter: added to the diagonal of K_zz.
      opening_noise: observation noise of the opening regressor, as a fraction of its signal variance.
      default_opening: opening (pixels) predicted when no positive label exists.
      selection: how :func:`selection_scores` ranks candidates. ``"lcb"``: the latent mean minus
        ``lcb_sd`` posterior standard deviations, which prefers candidates the model is sure of;
        ``"probability"``: Phi(mu / sqrt(1 + var)), the paper's. Paired over 20 Cornell
        replicates (``experiments/results/selection_rules/pooled.json``; ``lcb_sd = 2`` picked on
        replicates 0-4) the bound gains 45 choices and loses 22 (p = 0.007; 33 / 17 on the 15 it was
        not picked on), and on the simulated hammer, two labels, it chose the preferred part in
        21 of 21 views in each of 10 trials against 20.7 on average for the probability (18.7 with
        the simulation VAE before the committed one). On the simulated sweep it gains with few
        labels (4-24: 58 / 11, p = 8e-9) and ties with more (28-all: 43 / 31, p = 0.2;
        ``experiments/results/sim_selection_paired.json``).
      lcb_sd: standard deviations below the mean for ``selection="lcb"``.
    """

    kernel: Literal["rbf", "matern52"] = "rbf"
    hyperparameters: Literal["shared", "ard", "fixed"] = "shared"
    kernel_engine: Literal["matmul", "pairwise"] = "matmul"
    elbo_predictive: Literal["gpjax", "quadratic"] = "gpjax"
    num_inducing: int = 256
    batch_size: int | None = None
    steps: int = 100
    learning_rate: float = 0.05
    lengthscale: float = 1.0
    variance: float = 1.0
    jitter: float = 1e-4
    opening_noise: float = 0.1
    default_opening: float = 50.0
    selection: Selection = "lcb"
    lcb_sd: float = 2.0

    def __post_init__(self):
        # Checked here, not where they are used: there most are compared with one value, so an
        # unknown one would silently act as another (a misspelt "fixed" would learn the kernel).
        check_choices(self)
        for name in ("num_inducing", "steps", "batch_size"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"GPConfig.{name}: got {getattr(self, name)}; expected >= 1")


class PreferenceGP(eqx.Module):
    """A fitted classifier: the whitened variational family, its kernel and q(u) included, and how
    many positive training codes (labels, with their copies) it was fitted on: :func:`selection_key`
    needs to know whether there was one."""

    q: gpx.variational_families.WhitenedVariationalGaussian
    positives: jax.Array  # () int32


class OpeningGP(eqx.Module):
    """A fitted opening regressor: GP-regression weights on the labels' codes, on log openings."""

    kernel: gpx.kernels.AbstractKernel
    codes: jax.Array  # (M, D) regressor inputs: codes of up to M positives, the rest parked far away
    weights: jax.Array  # (M,) closed-form weights on the log openings, 0 on parked slots
    log_mean: jax.Array  # () prior mean of the log opening (log pixels)


def _kernel(config: GPConfig, lengthscale: jax.Array, variance: jax.Array, n_dims: int):
    cls = {"rbf": gpx.kernels.RBF, "matern52": gpx.kernels.Matern52}[config.kernel]
    engine = MatmulDistances() if config.kernel_engine == "matmul" else DenseKernelComputation()
    return cls(lengthscale=lengthscale, variance=variance, n_dims=n_dims, compute_engine=engine)


@_float32_products
def mean_pair_distance(codes, labels_mask, rows_per_block: int = 64):
    """Mean Euclidean distance over the pairs of distinct masked-in rows of ``codes (N, D)``;
    ``sqrt(2 D)`` without a pair.

    Row block by row block: the ``(N, N)`` matrix is never held, so a sweep's vmapped fits of a few
    thousand codes each fit in memory (290 fits of 5,850 codes would need 40 GB at once).
    """
    n, d = codes.shape
    m = labels_mask.astype(codes.dtype)
    sq = jnp.sum(jnp.square(codes), -1)

    def row_sum(row):  # sum over j != i of m_j |x_i - x_j|
        i, x, x_sq = row
        gram = codes @ x
        dist = jnp.sqrt(jnp.maximum(x_sq + sq - 2.0 * gram, 0.0) + 1e-12)
        return jnp.sum(jnp.where(jnp.arange(n) == i, 0.0, m * dist))

    total = jnp.sum(m * jax.lax.map(row_sum, (jnp.arange(n), codes, sq), batch_size=rows_per_block))
    pairs = m.sum() * (m.sum() - 1.0)
    return jnp.where(pairs > 0, total / jnp.maximum(pairs, 1.0), jnp.sqrt(2.0 * d))


def heuristic_kernel(codes, labels_mask, config: GPConfig):
    """The kernel a fit starts from: lengthscale = ``config.lengthscale`` x the labels' mean distance."""
    d = codes.shape[1]
    mean_dist = mean_pair_distance(codes, labels_mask)
    shape = (d,) if config.hyperparameters == "ard" else ()
    lengthscale = jnp.full(shape, config.lengthscale * mean_dist, codes.dtype)
    return _kernel(config, lengthscale, jnp.asarray(config.variance, codes.dtype), d)


def parked_slots(num_inducing: int, n_dims: int, dtype=jnp.float32) -> jax.Array:
    """Inducing inputs ``(M, D)`` for slots without a label: far apart and far from every code."""
    return _FAR * (1.0 + jnp.arange(num_inducing, dtype=dtype))[:, None] * jnp.ones((1, n_dims), dtype)


def random_order(mask, key) -> jax.Array:
    """``(N,)`` row indices: the masked-in rows of ``mask (N,)`` first, in a random order.

    Each row's sort key depends on its index alone (``fold_in``), so padding changes nobody's order.
    """
    n = mask.shape[0]
    priority = jax.vmap(lambda i: jax.random.uniform(jax.random.fold_in(key, i)))(jnp.arange(n))
    return jnp.argsort(jnp.where(mask, priority, 2.0))


def _fill_slots(codes, mask, order, num_slots: int) -> tuple[jax.Array, jax.Array]:
    """``num_slots`` inputs ``(M, D)`` from the masked-in rows of ``codes (N, D)``, taken in
    ``order (N,)`` (:func:`random_order` of ``mask``), the slots left over parked far away
    (:func:`parked_slots`); and which slots hold a row."""
    n, d = codes.shape
    slots = order[:num_slots] if n >= num_slots else jnp.concatenate([order, jnp.full((num_slots - n,), -1)])
    used = (slots >= 0) & mask[jnp.clip(slots, 0)]
    return jnp.where(used[:, None], codes[jnp.clip(slots, 0)], parked_slots(num_slots, d, codes.dtype)), used


def _initial_family(codes, labels_mask, order, config: GPConfig):
    # Valid labels first, in a random order (:func:`random_order`); the first M become the inducing inputs.
    z, used = _fill_slots(codes, labels_mask, order, config.num_inducing)

    prior = gpx.gps.Prior(mean_function=gpx.mean_functions.Zero(), kernel=heuristic_kernel(codes, labels_mask, config),
                          jitter=config.jitter)
    posterior = prior * gpx.likelihoods.Bernoulli()
    return gpx.variational_families.WhitenedVariationalGaussian(model=posterior, inducing_inputs=z), used


def frozen_kernel_gradients(grads, config: GPConfig):
    """ELBO gradients (a ``WhitenedVariationalGaussian`` pytree) with the kernel's zeroed when
    ``config.hyperparameters == "fixed"``; unchanged otherwise."""
    if config.hyperparameters != "fixed":
        return grads
    return eqx.tree_at(lambda q: q.model.prior.kernel, grads, replace_fn=lambda k: jax.tree.map(jnp.zeros_like, k))


@_float32_products
def quadratic_moments(q, codes) -> tuple[jax.Array, jax.Array]:
    """The marginal mean and variance ``(N,)`` each of a whitened family at ``codes (N, D)``, with
    no solve against the wide cross-covariance ``K_zx (M, N)``.

    With ``K_zz = L L^T`` and ``q(v) = N(mu, R R^T)``, gpjax's predictive solves ``A = L^-1 K_zx``
    and takes ``A^T mu`` and ``k_xx - |A|^2 + |R^T A|^2`` per column. The same moments are
    ``K_xz (L^-T mu)`` and ``k_xx + diag(K_xz C K_zx)`` with ``C = L^-T (R R^T - I) L^-1``, an
    ``(M, M)`` matrix from small solves: the ``(M, N)`` work is then one product forward and two
    backward, where gpjax's form makes six operations of that size, its wide solve among them, the
    piece that batches worst on a GPU (``experiments/bench_batching.py``).
    """
    kernel, jitter = q.model.prior.kernel, q.model.prior.jitter
    z = val(q.inducing_inputs)
    eye = jnp.eye(z.shape[0], dtype=z.dtype)
    l_inv = jsp.linalg.solve_triangular(stabilised_cholesky(kernel.gram(z).as_matrix(), jitter), eye, lower=True)
    root_t = val(q.variational_root_covariance).T @ l_inv
    # Two O(1 / jitter) terms that cancel to O(1): hence _float32_products.
    c = root_t.T @ root_t - l_inv.T @ l_inv
    kzx = kernel.cross_covariance(z, codes)
    mean = kzx.T @ (l_inv.T @ val(q.variational_mean)[:, 0])
    # float32 rounding of the cancellation may still dip below zero.
    variance = jnp.maximum(jax.vmap(lambda x: kernel(x, x))(codes) + jnp.sum(kzx * (c @ kzx), axis=0), 0.0)
    return mean, variance + jitter


@_float32_products
def negative_elbo(q, codes, labels, labels_mask, config: GPConfig = GPConfig(), data_weight=1.0):
    """-ELBO of the classifier on padded labels: codes (N, D), labels (N,) in {0, 1}, mask (N,);
    the marginals computed as ``config.elbo_predictive`` says; the data term times ``data_weight``
    (``n / B`` for a minibatch of ``B`` of ``n`` codes, :func:`minibatch`)."""
    if config.elbo_predictive == "quadratic":
        mean, variance = quadratic_moments(q, codes)
    else:
        qx = q.condition(None)(codes, covariance="diagonal")
        mean, variance = qx.mean, qx.variance
    ell = q.model.likelihood.expected_log_likelihood(labels[:, None], mean[:, None], variance[:, None])
    return -(data_weight * jnp.sum(jnp.where(labels_mask, ell.reshape(-1), 0.0)) - q.prior_kl())


def minibatch(order, labels_mask, step, batch_size: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Step ``step``'s rows ``(B,)``, their mask ``(B,)`` and the data term's weight ``()``.

    ``order (N,)`` is :func:`random_order` of ``labels_mask (N,)``. With ``n`` masked-in rows and
    ``n > B`` the step takes the ``step``-th window of ``B`` consecutive rows of that order (wrapping
    round, so distinct rows) and weighs them ``n / B``; with ``n <= B`` it takes every masked-in row
    at weight 1, the exact ELBO. Both under one trace, since ``n`` is a traced count.
    """
    n = jnp.sum(labels_mask, dtype=jnp.int32)
    window = (step * batch_size + jnp.arange(batch_size)) % jnp.maximum(n, 1)
    every = n <= batch_size
    rows = jnp.where(every, order[:batch_size], order[window])
    weight = jnp.where(every, 1.0, n / batch_size)
    return rows, labels_mask[rows], weight


@partial(jax.jit, static_argnames="config")
def fit(codes, labels, labels_mask, key, config: GPConfig = GPConfig()) -> PreferenceGP:
    """Fits the classifier to padded labels.

    Args:
      codes: ``(N, D)`` latent codes of the labeled grasps.
      labels: ``(N,)`` 1 for positive, 0 for negative.
      labels_mask: ``(N,)`` bool, False on padding.
      key: PRNG key (inducing-point order).

    Returns a :class:`PreferenceGP`; vmap this function over leading axes of every argument but
    ``config`` to fit many label sets at once.
    """
    codes = jnp.asarray(codes, jnp.float32)
    labels = jnp.asarray(labels, jnp.float32)
    labels_mask = jnp.asarray(labels_mask, bool)
    if codes.ndim != 2 or labels.shape != codes.shape[:1] or labels_mask.shape != codes.shape[:1]:
        raise ValueError(f"gp.fit: codes {codes.shape}, labels {labels.shape}, labels_mask {labels_mask.shape}; "
                         "expected (N, D), (N,), (N,)")
    # One random order of the labels: its first M are the inducing inputs, its windows the minibatches.
    order = random_order(labels_mask, key)
    q0, _ = _initial_family(codes, labels_mask, order, config)
    params, static = eqx.partition(q0, eqx.is_inexact_array)
    optimizer = optax.adam(config.learning_rate)
    # Inducing inputs move only when there are more labels than inducing points; otherwise they
    # *are* the labels (exact GP). Decided on the labels' count, not on the padded length.
    learn_inducing = labels_mask.sum() > config.num_inducing
    batched = config.batch_size is not None and config.batch_size < codes.shape[0]

    def loss(p, i):
        if not batched:
            return negative_elbo(eqx.combine(p, static), codes, labels, labels_mask, config)
        rows, mask, weight = minibatch(order, labels_mask, i, config.batch_size)
        return negative_elbo(eqx.combine(p, static), codes[rows], labels[rows], mask, config, weight)

    def step(carry, i):
        p, state = carry
        value, grads = jax.value_and_grad(loss)(p, i)
        grads = eqx.tree_at(lambda q: q.inducing_inputs.value, grads,
                            replace_fn=lambda g: jnp.where(learn_inducing, g, 0.0))
        grads = frozen_kernel_gradients(grads, config)
        # No label at all: leave the prior untouched (the ELBO is then the KL alone).
        grads = jax.tree.map(lambda g: jnp.where(labels_mask.any(), g, 0.0), grads)
        updates, state = optimizer.update(grads, state, p)
        return (optax.apply_updates(p, updates), state), value

    (params, _), _ = jax.lax.scan(step, (params, optimizer.init(params)), jnp.arange(config.steps))
    return PreferenceGP(q=eqx.combine(params, static), positives=positive_count(labels, labels_mask))


def positive_count(labels, labels_mask) -> jax.Array:
    """``()`` int32: how many of the masked-in labels ``(N,)`` are positive."""
    return jnp.sum(jnp.asarray(labels_mask, bool) & (jnp.asarray(labels) > 0.5), dtype=jnp.int32)


@partial(jax.jit, static_argnames="config")
@_float32_products
def fit_opening(codes, openings, positive_mask, kernel, config: GPConfig = GPConfig()) -> OpeningGP:
    """GP regression of the log openings ``(N,)`` of the masked-in positives on their codes ``(N, D)``.

    ``kernel`` gives the correlation structure (the classifier's learned kernel,
    ``model.q.model.prior.kernel``, used as a correlation); the prior mean is the positives' mean
    log opening (``log(config.default_opening)`` without positives), the noise
    ``config.opening_noise`` of the signal variance (which cancels from the predictive mean).

    Log, because an opening is a scale and the rectangle metric compares widths by their ratio
    (IoU): the regressor predicts a geometric mean, which one wide label pulls up less than an
    arithmetic one. On the Cornell every-budget sweep that choice is right on 26 test-scene
    choices where regression on pixels is wrong, and wrong on 4 (experiments/RESULTS.md, label-budget
    sweep).

    Subset of regressors on ``M = config.num_inducing`` of the positives (a fixed random choice,
    the rest of the ``M`` slots parked far away): the predictive mean uses every positive, in
    ``O(N M^2)`` time and ``O(N M)`` memory, and equals exact GP regression while there are at most
    ``M`` positives. Exact regression needs ``N x N``: with label copies (10 codes per label) a
    few thousand labels' matrices no longer fit in memory once vmapped over a sweep.
    """
    codes = jnp.asarray(codes, jnp.float32)
    # Masked-out slots may hold anything (padding zeros): they get log 1 = 0 and weight 0. Openings
    # below 1 px (no real gripper) count as 1 px, so the log stays finite.
    log_openings = jnp.log(jnp.where(positive_mask, jnp.maximum(jnp.asarray(openings, jnp.float32), 1.0), 1.0))
    m = positive_mask.astype(jnp.float32)
    count = m.sum()
    log_mean = jnp.where(count > 0, jnp.sum(m * log_openings) / jnp.maximum(count, 1.0),
                         jnp.log(config.default_opening))

    order = random_order(positive_mask, jax.random.key(0))
    z, used = _fill_slots(codes, positive_mask, order, config.num_inducing)

    # log opening(x) = log_mean + c(x, Z) (nu C_zz + C_zx C_xz)^-1 C_zx r with correlations c = k / variance,
    # noise ratio nu and residuals r; through C_zz = L L^T, A = L^-1 C_zx and B = I + A A^T / nu
    # (eigenvalues >= 1) the weights are L^-T B^-1 A r / nu, stable in float32 for thousands of codes.
    variance = val(kernel.variance)
    eye = jnp.eye(config.num_inducing)
    lzz = jnp.linalg.cholesky(kernel.gram(z).as_matrix() / variance + config.jitter * eye)
    a = jsp.linalg.solve_triangular(lzz, kernel.cross_covariance(z, codes) / variance * m[None, :], lower=True)
    nu = config.opening_noise
    b = jsp.linalg.cho_factor(eye + a @ a.T / nu, lower=True)
    inner = jsp.linalg.cho_solve(b, a @ (m * (log_openings - log_mean))) / nu
    weights = jsp.linalg.solve_triangular(lzz.T, inner, lower=False)
    return OpeningGP(kernel=kernel, codes=z, weights=weights * used, log_mean=log_mean)


@jax.jit
@_float32_products
def predict(model: PreferenceGP, codes: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Scores new codes ``(M, D)``.

    Returns ``(probability, latent_mean, latent_variance)``, each ``(M,)``: the probability that the
    expert would choose each grasp, Phi(mu / sqrt(1 + var)), and the latent GP's moments (for
    uncertainty-driven queries).
    """
    qx = model.q.condition(None)(codes, covariance="diagonal")
    mean, variance = qx.mean.reshape(-1), qx.variance.reshape(-1)
    prob = jsp.stats.norm.cdf(mean / jnp.sqrt(1.0 + variance))
    return prob, mean, variance


def selection_key(prob: jax.Array, mean: jax.Array, variance: jax.Array, positives: jax.Array,
                  config: GPConfig = GPConfig()) -> jax.Array:
    """The key ``(M,)`` by which the best candidate is chosen (``config.selection``), from
    :func:`predict`'s ``(M,)`` outputs of a model fitted on ``positives`` positive codes
    (``PreferenceGP.positives``), for callers that have them already.

    Without a positive label (or any label) every code gets the same key, so the choice is
    uniformly random. Such a model can say only what to avoid: the bound is then surest of the
    candidates most like the negatives, and the highest probability falls on outliers of the code
    space. Fitted on 1-16 negative Cornell labels alone, the bound chose right on 16-25 % of the test
    scenes and the probability on 26-30 %, where a random candidate is right on 36 %
    (``experiments/results/negatives_only.json``).
    """
    key = prob if config.selection == "probability" else mean - config.lcb_sd * jnp.sqrt(variance)
    return jnp.where(positives > 0, key, 0.0)


def chosen_by(model: PreferenceGP, config: GPConfig = GPConfig()) -> str:
    """How :func:`selection_key` chooses for ``model``: ``config.selection``, or ``"random"`` when it
    was fitted on no positive code (every candidate then ties)."""
    return config.selection if int(model.positives) > 0 else "random"


def selection_scores(model: PreferenceGP, codes: jax.Array, config: GPConfig = GPConfig()) -> jax.Array:
    """:func:`selection_key` of the codes ``(M, D)``: ``(M,)``."""
    return selection_key(*predict(model, codes), model.positives, config)


def add_selection_argument(parser: argparse.ArgumentParser, default: str = GPConfig.selection) -> None:
    """``--selection lcb|probability``: ``GPConfig.selection`` for a script or command."""
    parser.add_argument("--selection", choices=SELECTION_RULES, default=default,
                        help=f"rule for the best candidate (GPConfig.selection; default {default}; "
                             "'probability' is the paper's)")


@jax.jit
@_float32_products
def predict_opening(model: OpeningGP, codes: jax.Array) -> jax.Array:
    """Gripper openings (M,) in pixels for codes (M, D)."""
    cross = model.kernel.cross_covariance(codes, model.codes) / val(model.kernel.variance)
    return jnp.exp(model.log_mean + cross @ model.weights)
