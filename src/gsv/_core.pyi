"""Type stub of ``gsv._core``, the compiled kernel (C++ sources in ``src/gsv/_native/``).

A :class:`TransformPath` is a path of ``n_hops`` Transform hops, bound once (one ``set_*`` call
per hop; binding again is how a hop follows its buffer when it grows or moves) and evaluated many
times. A hop is a constant 4x4 matrix, an analytic timeline (Chebyshev records, a polynomial
translation, a constant-rate rotation: ``set_chebyshev``, ``set_polynomial``, ``set_spin``) or
the samples ``times[lo:hi]``, ``params[lo:hi]`` of a
sample buffer (kept by reference, not copied), interpolated ``LINEAR`` (linear translation,
slerp rotation), ``HOLD`` or ``HERMITE`` (cubic, with the samples' rates), exactly as gsv's
Python path (``gsv.timelines._lookup``); ``inverted`` hops contribute their inverse. The value
is the product of the hops in order. A time outside some hop's samples is "not covered" (None,
or ``covered`` False): the caller then takes gsv's generic path (extrapolation, prediction,
the right error).

Bad arguments to ``set_*`` raise ``TypeError`` (dtype, kind) or ``ValueError`` (shape,
contiguity, index, range); the Python side wraps them in gsv's errors.
"""

import numpy as np
from numpy.typing import NDArray

#: interpolation codes of :meth:`TransformPath.set_sampled`
LINEAR: int
HOLD: int
HERMITE: int
#: or-ed into an interpolation code: covariances blended in the position/attitude errors
POSE_COVARIANCE: int
#: batches of at least this many hop evaluations (times x hops) run on two threads
THREAD_WORK: int

class TransformPath:
    def __init__(self, n_hops: int) -> None: ...
    @property
    def n_hops(self) -> int: ...
    @property
    def bound(self) -> bool:
        """Every hop has been set."""
    def set_constant(
        self,
        k: int,
        matrix: NDArray[np.float64],
        inverted: bool,
        rate: NDArray[np.float64] | None = None,
        cov: NDArray[np.float64] | None = None,
    ) -> None:
        """Hop ``k`` is the constant ``matrix`` (4, 4) float64 (copied), with the left tangent
        ``rate`` (6,) and covariance ``cov`` (6, 6) of the stored value (zero when None)."""
    def set_sampled(
        self,
        k: int,
        times: NDArray[np.float64],
        params: NDArray[np.float64],
        lo: int,
        hi: int,
        interpolation: int,
        inverted: bool,
        rates: NDArray[np.float64] | None = None,
        covs: NDArray[np.float64] | None = None,
    ) -> None:
        """Hop ``k`` reads samples ``[lo, hi)`` of ``times`` (cap,) and ``params``
        (cap, 4, 4) (and the samples' stored rates (cap, 6), which ``HOLD`` reports, and
        covariances (cap, 6, 6), linear between samples, held under ``HOLD``), float64
        C-contiguous, in place (references kept, no copy); ``HERMITE`` needs ``rates``. The
        bound samples must not change
        while bound (gsv's sample buffers never rewrite a published sample): the per-interval
        slerp data is cached with the arrays, and kept when the same arrays are bound again
        with another ``lo`` / ``hi``."""
    def set_chebyshev(
        self,
        k: int,
        coefficients: NDArray[np.float64],
        velocity_coefficients: NDArray[np.float64] | None,
        init: float,
        intlen: float,
        scale: float,
        rotation: NDArray[np.float64],
        start: float,
        end: float,
        inverted: bool,
        cov: NDArray[np.float64] | None = None,
    ) -> None:
        """Hop ``k`` is Chebyshev records as gsv's ``ChebyshevTimeline`` (SPK types 2 and 3):
        record ``r`` covers ``[init + r intlen, init + (r + 1) intlen]``, translation ``scale``
        times the series of ``coefficients`` (records, n, 3) (velocity: the series of
        ``velocity_coefficients`` (records, nv, 3), or the derivative), with the fixed
        ``rotation`` (3, 3); arrays of any strides read in place (references kept); answers in
        ``[start, end]``, with the one covariance ``cov`` (6, 6)."""
    def set_polynomial(
        self,
        k: int,
        coefficients: NDArray[np.float64],
        epoch: float,
        rotation: NDArray[np.float64],
        start: float,
        end: float,
        inverted: bool,
        cov: NDArray[np.float64] | None = None,
    ) -> None:
        """Hop ``k`` is gsv's ``PolynomialTimeline``: translation
        ``sum_k coefficients[k] (t - epoch)^k`` ((n, 3), read in place) with the fixed
        ``rotation``; answers in ``[start, end]``."""
    def set_spin(
        self,
        k: int,
        rotation_at_epoch: NDArray[np.float64],
        angular_velocity: NDArray[np.float64],
        epoch: float,
        translation: NDArray[np.float64],
        start: float,
        end: float,
        inverted: bool,
        cov: NDArray[np.float64] | None = None,
    ) -> None:
        """Hop ``k`` is gsv's ``ConstantRateRotation``: rotation
        ``Exp(angular_velocity (t - epoch)) rotation_at_epoch``, fixed ``translation`` (3,);
        answers in ``[start, end]``."""
    def set_range(self, k: int, lo: int, hi: int) -> None:
        """Sampled hop ``k`` now reads samples ``[lo, hi)`` of the arrays it is bound to (an
        append in place, a window drop): the cheap re-binding, no arrays passed."""
    def set_dependencies(
        self, index: NDArray[np.int64], blocks: NDArray[np.float64]
    ) -> None:
        """The cross-covariances ``E[xi_i xi_jᵀ]`` (P, 6, 6) between the stored perturbations
        of hops ``index[p] = (i, j)``, i < j (P, 2) int64, constant; replaces the previous ones
        (none at first)."""
    def watch(self, cell: object) -> None:
        """Follow the epoch ``cell``, an int64 buffer of one element (gsv's sample epoch,
        ``gsv.timelines.sample_epoch_cell()``), kept alive and read in place by :meth:`query`;
        anything else raises ``TypeError``."""
    def set_epoch(self, epoch: int) -> None:
        """The epoch the bindings are current for (after following every hop's buffer)."""
    def query(
        self, t: float
    ) -> NDArray[np.float64] | tuple[NDArray[np.float64], NDArray[np.float64]] | bool | None:
        """The fast lane's one call: ``False`` when the watched cell no longer reads the epoch
        set last (follow the buffers, then ask again); otherwise :meth:`evaluate_any`."""
    def evaluate_any(
        self, t: float
    ) -> NDArray[np.float64] | tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The (4, 4) value at ``t``, or ``(value, covariance (6, 6))`` when some hop has a
        covariance or the path has dependencies; None when some hop does not cover ``t``."""
    def evaluate(self, t: float) -> NDArray[np.float64] | None:
        """The path's (4, 4) value at ``t``, read-only; None when some hop's samples do not
        cover ``t``."""
    def evaluate_rate(
        self, t: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The (4, 4) value and its left tangent rate (6,) at ``t`` (gsv's ``derivative``: each
        hop's rate transported by the product of the hops before it), or None."""
    def evaluate_cov(
        self, t: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """The (4, 4) value and its first-order covariance (6, 6) at ``t`` (``J Σ_joint Jᵀ``:
        ``J_i = +Ad(P_{i-1})`` for a forward hop, ``-Ad(P_i)`` for an inverted one, with the
        hops' covariances and the dependencies), or None."""
    def _evaluate_nb(self, t: float) -> NDArray[np.float64] | None:
        """:meth:`evaluate` through nanobind's own array return (for the benchmark)."""
    def evaluate_many(
        self, t: NDArray[np.float64], threads: int = 0
    ) -> tuple[NDArray[np.float64], bool]:
        """Values (M, 4, 4), read-only, at times ``t`` (M,), with the GIL released;
        ``covered`` is False when some time is not covered by every hop (those rows are NaN).
        ``threads``: 0 chooses (two threads from :data:`THREAD_WORK` hop evaluations), 1 or 2."""
    def evaluate_many_rate(
        self, t: NDArray[np.float64], threads: int = 0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
        """:meth:`evaluate_many` with the rates (M, 6)."""
    def evaluate_many_cov(
        self, t: NDArray[np.float64], threads: int = 0
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], bool]:
        """:meth:`evaluate_many` with the covariances (M, 6, 6)."""
