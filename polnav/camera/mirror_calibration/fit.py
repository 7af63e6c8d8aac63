"""The mirror's centre and shape fitted to measured normals (thesis section 4.2.2, step 1;
:mod:`polnav.camera.mirror_calibration`): weighted least squares on the DoP and AoP of
unpolarized light, with weights and sample selection held per pass."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from polnav.camera.mirror_calibration.normals import MirrorNormals
from polnav.camera.spec import CameraSpec, CatadioptricSpec
from polnav.errors import PolnavError
from polnav.geometry import wrap_angle
from polnav.optics.fresnel import ALUMINIUM_INDEX
from polnav.optics.mirror_spec import MIRROR_PARAMETERS, MIRROR_SHAPES, MirrorSpec
from polnav.optics.mirrors import mirror_from_spec
from polnav.optics.unpolarized import unpolarized_reflection_dop

__all__ = ["DEFAULT_FREE", "MirrorFit", "fit_mirror", "fit_mirror_normals"]

#: Parameters :func:`fit_mirror` fits by default, per shape (the rest are held at ``initial``).
DEFAULT_FREE: dict[str, tuple[str, ...]] = {
    "spherical": ("cx", "cy", "R_m"),
    "uniform": ("cx", "cy", "tmax_deg"),
    "parabolic": ("cx", "cy", "h_m"),
    "hyperbolic": ("cx", "cy", "h_m", "e"),
}
_GEOMETRY = ("cx", "cy", "pixel_scale_m")


@dataclass(frozen=True)
class MirrorFit:
    """Result of :func:`fit_mirror`.

    ``values``: every parameter after the fit (``cx``, ``cy`` pixels, ``pixel_scale_m`` and the
    shape's parameters, metres / degrees); ``sigma``: first-order standard deviation of each free
    parameter, ``sqrt(diag((J^T J)^-1))`` scaled by ``sqrt(chi2_dof)`` when that exceeds 1
    (the weights are taken as inverse standard deviations); ``free``: the fitted names;
    ``used``: the samples the last pass used ``(N,)`` (bool); ``residual_theta``,
    ``residual_psi``: unweighted residuals per sample (radians; for a fit on the DoP,
    ``residual_theta`` is the DoP residual instead), NaN where unused; ``chi2_dof``: the weighted
    sum of squares over the degrees of freedom (about 1 when the weights are right);
    ``mirror``, ``centre_px``, ``pixel_scale_m``: the fitted camera values.
    """

    shape: str
    values: dict[str, float]
    sigma: dict[str, float]
    free: tuple[str, ...]
    used: NDArray[np.bool_]
    residual_theta: NDArray[np.float64]
    residual_psi: NDArray[np.float64]
    chi2_dof: float
    success: bool
    message: str

    @property
    def mirror(self) -> MirrorSpec:
        return _mirror_spec(self.shape, self.values)

    @property
    def centre_px(self) -> tuple[float, float]:
        return (self.values["cx"], self.values["cy"])

    @property
    def pixel_scale_m(self) -> float:
        return self.values["pixel_scale_m"]

    def camera_spec(self, spec: CatadioptricSpec) -> CatadioptricSpec:
        """``spec`` with the fitted mirror (of the same index), centre and pixel scale."""
        if not isinstance(spec, CatadioptricSpec):
            raise PolnavError(f'a mirror fit updates a "catadioptric" camera spec, got model {spec.model!r}')
        return replace(spec, mirror=replace(self.mirror, index=spec.mirror.index), centre_px=self.centre_px,
                       pixel_scale_m=self.pixel_scale_m)


def fit_mirror(theta: ArrayLike, psi: ArrayLike, u: ArrayLike, v: ArrayLike, weights: ArrayLike | None,
               shape: str, initial: Mapping[str, float] | CatadioptricSpec, *, free: Sequence[str] | None = None,
               dop: ArrayLike | None = None, dop_sigma: ArrayLike | None = None,
               psi_noise: ArrayLike | None = None, min_snr: float = 5.0,
               index: complex = ALUMINIUM_INDEX, max_passes: int = 5) -> MirrorFit:
    """Fit the mirror's centre and shape to measured normals (weighted least squares,
    ``scipy.optimize.least_squares``, trust-region reflective within the parameters' bounds).

    ``theta``, ``psi``, ``u``, ``v`` ``(N,)`` as in :class:`MirrorNormals`; ``weights`` ``(N, 2)``
    (inverse standard deviations of theta and psi, e.g. :attr:`MirrorNormals.weights`), ``(N,)``
    (both alike) or None (ones). ``shape``: ``spherical``, ``uniform``, ``parabolic`` or
    ``hyperbolic``. ``initial``: the starting values, a mapping with ``cx``, ``cy``,
    ``pixel_scale_m`` and the shape's parameters (:class:`~polnav.optics.mirror_spec.MirrorSpec` names:
    ``R_m``, ``h_m``, ``e``, ``tmax_deg``, ``rim_m``), or a catadioptric
    :class:`~polnav.camera.spec.CatadioptricSpec` of that shape. ``free``: the names to fit (default
    :data:`DEFAULT_FREE` of the shape; the others are held).

    The model at pixel ``(u, v)``: ``x = (u - cx) s``, ``y = (v - cy) s``, ``theta_m = theta(r)``
    of the mirror (held at the rim's value beyond the rim) and ``psi_m = atan2(y, x)``. Residuals:

    * with ``dop``, ``dop_sigma`` and ``psi_noise`` (as :func:`estimate_mirror_normals` gives
      them: pass :func:`fit_mirror_normals` the :class:`MirrorNormals`), on the measurement
      itself: ``(dop - U(theta_m)) / dop_sigma`` and ``U(theta_m) wrap(psi - psi_m) / psi_noise``,
      ``U`` = :func:`~polnav.optics.unpolarized.unpolarized_reflection_dop` for ``index`` (``weights``
      are then unused). This is the unbiased form: inverting a noisy DoP to an angle, and
      weighting by the measured DoP, both bias the fit; and it holds on both sides of the DoP's
      maximum. Samples are used where the model's DoP is at least ``min_snr`` times
      ``dop_sigma`` (a selection by the model, not by the noisy measurement; below about 5 the
      AoP's own bias under unequal S1 / S2 noise starts to show), re-selected after each fit
      until the selection settles (at most ``max_passes`` fits);
    * else on the angles, ``w_theta (theta - theta_m)`` and ``w_psi wrap(psi - psi_m)``, on
      every sample with finite values.

    Raises PolnavError for bad inputs, and when the normals cannot separate the free parameters
    (a rank-deficient Jacobian, e.g. a mirror's size together with ``pixel_scale_m``).
    """
    if shape not in MIRROR_SHAPES:
        raise PolnavError(f"mirror shape must be one of {', '.join(MIRROR_SHAPES)}, got {shape!r}")
    th, ps, uu, vv = (_flat(a, name) for a, name in ((theta, "theta"), (psi, "psi"), (u, "u"), (v, "v")))
    n = th.size
    if not (ps.size == uu.size == vv.size == n):
        raise PolnavError(f"theta, psi, u and v must have the same length, got {th.size}, {ps.size}, {uu.size}, {vv.size}")
    if weights is None:
        w = np.ones((n, 2))
    else:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape == (n,):
            w = np.stack([w, w], axis=-1)
        if w.shape != (n, 2) or np.any(np.isnan(w)) or np.any(w < 0) or np.any(np.isinf(w)):
            raise PolnavError(f"weights must be (N,) or (N, 2) finite non-negative numbers for N = {n}, got shape "
                              f"{w.shape}")
    extra = (dop, dop_sigma, psi_noise)
    on_dop = any(x is not None for x in extra)
    if on_dop:
        if any(x is None for x in extra):
            raise PolnavError("give all of dop, dop_sigma and psi_noise to fit on the DoP (or none to fit on theta)")
        pd, sd, pn = _flat(dop, "dop"), _flat(dop_sigma, "dop_sigma"), _flat(psi_noise, "psi_noise")
        if not (pd.size == sd.size == pn.size == n):
            raise PolnavError(f"dop, dop_sigma and psi_noise must have N = {n} samples, got {pd.size}, {sd.size}, "
                              f"{pn.size}")
        good = np.isfinite(pd) & np.isfinite(sd) & (sd > 0) & np.isfinite(pn) & (pn > 0)
    else:
        pd = sd = pn = np.full(n, np.nan)
        good = np.isfinite(th)
    good &= np.isfinite(ps) & np.isfinite(uu) & np.isfinite(vv)
    snr_min = float(min_snr)
    if not (math.isfinite(snr_min) and snr_min >= 0):
        raise PolnavError(f"min_snr must be a finite number >= 0, got {min_snr!r}")

    start = _initial_values(initial, shape)
    allowed = _GEOMETRY + MIRROR_SHAPES[shape]["required"] + MIRROR_SHAPES[shape]["optional"]
    names = tuple(DEFAULT_FREE[shape] if free is None else free)
    if len(set(names)) != len(names) or not names:
        raise PolnavError(f"free must name distinct parameters, got {list(names)}")
    for k in names:
        if k not in allowed:
            raise PolnavError(f"cannot fit {k!r} for a {shape} mirror (parameters: {', '.join(allowed)})")
        if start.get(k) is None:
            raise PolnavError(f"free parameter {k!r} needs an initial value")
    if not start["pixel_scale_m"] > 0:
        raise PolnavError(f"initial pixel_scale_m must be > 0, got {start['pixel_scale_m']!r}")
    try:
        mirror_from_spec(_mirror_spec(shape, start))
    except PolnavError as e:
        raise PolnavError(f"initial mirror parameters are invalid: {e}") from None

    def values_of(x: NDArray) -> dict[str, float | None]:
        vals = dict(start)
        vals.update(zip(names, (float(a) for a in x)))
        return vals

    def model(vals: Mapping[str, float | None]) -> tuple[NDArray, NDArray] | None:
        try:
            mirror = mirror_from_spec(_mirror_spec(shape, vals))
        except PolnavError:
            return None
        s = vals["pixel_scale_m"]
        xm, ym = (uu - vals["cx"]) * s, (vv - vals["cy"]) * s
        tm = mirror.normal_zenith(np.minimum(np.hypot(xm, ym), mirror.rim_radius_m))
        return tm, np.arctan2(ym, xm)

    def select(vals) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
        """The samples to use and the psi weights, from the model at ``vals`` (held during a pass)."""
        if not on_dop:
            return good.copy(), w[:, 1]
        tm, _ = model(vals)
        um = unpolarized_reflection_dop(index, tm)
        with np.errstate(divide="ignore", invalid="ignore"):
            return good & (um >= snr_min * sd), um / pn

    lo = np.array([_bounds(k)[0] for k in names])
    hi = np.array([_bounds(k)[1] for k in names])
    x = np.clip(np.array([start[k] for k in names], dtype=np.float64), lo, hi)
    use, w_psi = select(start)
    res = None
    for _ in range(max(int(max_passes), 1)):
        if 2 * use.sum() <= len(names):
            raise PolnavError(f"{int(use.sum())} usable samples cannot determine {len(names)} parameters "
                              f"({', '.join(names)})")
        idx = np.flatnonzero(use)
        th_u, ps_u, pd_u, sd_u, wt_u, wp_u = th[idx], ps[idx], pd[idx], sd[idx], w[idx, 0], w_psi[idx]

        def residuals(x: NDArray, idx=idx, th_u=th_u, ps_u=ps_u, pd_u=pd_u, sd_u=sd_u, wt_u=wt_u,
                      wp_u=wp_u) -> NDArray:
            got = model(values_of(x))
            if got is None:  # parameters outside a shape's domain (e.g. the hyperbolic constraint)
                return np.full(2 * idx.size, 1e3)
            tm, pm = got[0][idx], got[1][idx]
            r_t = (pd_u - unpolarized_reflection_dop(index, tm)) / sd_u if on_dop else wt_u * (th_u - tm)
            return np.concatenate([r_t, wp_u * _wrap(ps_u - pm)])

        res = least_squares(residuals, x, bounds=(lo, hi), x_scale="jac", method="trf")
        step = res.x - x
        x = res.x
        new_use, new_w = select(values_of(x))
        # Weights that move with the parameters inside one solve would let the fit lower its cost
        # by shrinking them (a bias): they are held per pass, and the passes repeat until settled.
        J = res.jac
        with np.errstate(divide="ignore", invalid="ignore"):
            sig = np.sqrt(np.diag(np.linalg.pinv(J.T @ J)))
        settled = np.array_equal(new_use, use) and np.all(np.abs(step) <= 1e-3 * np.where(sig > 0, sig, np.inf))
        use, w_psi = new_use, new_w
        if settled or not on_dop:
            break

    J = res.jac
    norms = np.linalg.norm(J, axis=0)
    sv = np.linalg.svd(J / np.where(norms > 0, norms, 1.0), compute_uv=False) if np.all(norms > 0) else np.zeros(1)
    if sv.size < len(names) or not sv[-1] > 1e-6 * sv[0]:
        raise PolnavError(
            f"the normals cannot separate the free parameters {list(names)} of a {shape} mirror (rank-deficient "
            "fit): a mirror's size and pixel_scale_m scale together; hold one of them"
        )
    m = res.fun.size
    dof = max(m - len(names), 1)
    chi2_dof = float(np.sum(res.fun**2) / dof)
    cov = np.linalg.inv(J.T @ J) * max(chi2_dof, 1.0)
    vals = values_of(x)
    r_theta = np.full(n, np.nan)
    r_psi = np.full(n, np.nan)
    k = m // 2
    with np.errstate(divide="ignore", invalid="ignore"):
        r_theta[idx] = res.fun[:k] * sd[idx] if on_dop else res.fun[:k] / w[idx, 0]
        r_psi[idx] = res.fun[k:] / wp_u
    return MirrorFit(
        shape=shape,
        values={key: val for key, val in vals.items() if val is not None},
        sigma={key: float(np.sqrt(cov[i, i])) for i, key in enumerate(names)},
        free=names,
        used=use,
        residual_theta=r_theta,
        residual_psi=r_psi,
        chi2_dof=chi2_dof,
        success=bool(res.success),
        message=str(res.message),
    )


def fit_mirror_normals(normals: MirrorNormals, shape: str, initial: Mapping[str, float] | CatadioptricSpec,
                       **kwargs) -> MirrorFit:
    """:func:`fit_mirror` on the DoP and AoP of :func:`estimate_mirror_normals` (the unbiased
    form); ``kwargs`` as :func:`fit_mirror` (``free``, ``min_snr``, ``index``, ``max_passes``)."""
    if not isinstance(normals, MirrorNormals):
        raise PolnavError(f"expected MirrorNormals, got {type(normals).__name__}")
    return fit_mirror(normals.theta, normals.psi, normals.u, normals.v, None, shape, initial,
                      dop=normals.dop, dop_sigma=normals.dop_sigma, psi_noise=normals.psi_noise, **kwargs)


# -- helpers ------------------------------------------------------------------------------
def _wrap(a: NDArray) -> NDArray:
    """Angle in ``(-pi, pi]``: the geometry wrap mirrored."""
    return -wrap_angle(-a)


def _flat(a: ArrayLike, name: str) -> NDArray[np.float64]:
    x = np.asarray(a, dtype=np.float64)
    if x.ndim != 1:
        raise PolnavError(f"{name} must be a flat array of samples, got shape {x.shape}")
    return x


def _initial_values(initial: Mapping[str, float] | CatadioptricSpec, shape: str) -> dict[str, float | None]:
    keys = _GEOMETRY + MIRROR_PARAMETERS
    if isinstance(initial, CameraSpec) and not isinstance(initial, CatadioptricSpec):
        raise PolnavError(f'initial must be a "catadioptric" camera spec, got model {initial.model!r}')
    if isinstance(initial, CatadioptricSpec):
        if initial.mirror.shape != shape:
            raise PolnavError(f"initial camera spec has a {initial.mirror.shape} mirror, the fit a {shape} one")
        out: dict[str, float | None] = {k: getattr(initial.mirror, k) for k in MIRROR_PARAMETERS}
        out.update(cx=float(initial.centre_px[0]), cy=float(initial.centre_px[1]),
                   pixel_scale_m=float(initial.pixel_scale_m))
        return out
    if not isinstance(initial, Mapping):
        raise PolnavError(f"initial must be a mapping of parameter values or a CatadioptricSpec, got {type(initial).__name__}")
    unknown = [k for k in initial if k not in keys]
    if unknown:
        raise PolnavError(f"unknown initial parameter(s) {unknown} (known: {', '.join(keys)})")
    out = {k: None for k in keys}
    for k, val in initial.items():
        if val is not None:
            if isinstance(val, (bool, np.bool_)) or not isinstance(val, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(float(val)):
                raise PolnavError(f"initial {k} must be a finite number, got {val!r}")
            out[k] = float(val)
    for k in _GEOMETRY:
        if out[k] is None:
            raise PolnavError(f"initial needs {k} (the geometry: {', '.join(_GEOMETRY)})")
    return out


def _mirror_spec(shape: str, vals: Mapping[str, float | None]) -> MirrorSpec:
    need = MIRROR_SHAPES[shape]
    params = {k: vals.get(k) for k in need["required"] + need["optional"]}
    return MirrorSpec(shape=shape, **params)


def _bounds(name: str) -> tuple[float, float]:
    if name in ("cx", "cy"):
        return -np.inf, np.inf
    if name == "e":
        return 1.0 + 1e-9, np.inf
    if name == "tmax_deg":
        return 1e-6, 90.0 - 1e-6
    return 1e-12, np.inf  # lengths
