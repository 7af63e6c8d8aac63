"""The catadioptric calibration ``T^-1`` in its structured form (five numbers per sample):
``T^-1 = [[A', B', 0], [B', A', 0], [0, 0, C']] @ R3(g)`` with ``R3`` the 3x3 block of
:func:`polnav.optics.mueller.rotator`, applied as ``u1 + i u2 = w (t1 + i t2)``,
``w = cos 2g - i sin 2g``, then ``S0 = A' t0 + B' u1``, ``S1 = B' t0 + A' u1``, ``S2 = C' u2``
(:mod:`polnav.camera.catadioptric`, "Structure of the calibration")."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from polnav.errors import PolnavError
from polnav.parallel import map_chunks

__all__ = ["StructuredInverse"]


class StructuredInverse:
    """The catadioptric calibration ``T^-1`` of samples of shape ``S`` in its structured form
    (module docstring, "Structure of the calibration"): ``coefficients`` ``(3,) + S`` =
    ``(A', B', C')`` (planar, contiguous), ``rotation`` ``S`` complex ``w = cos 2g - i sin 2g``,
    ``well_conditioned`` ``S`` (as :meth:`CatadioptricLens.stokes_transfer_inverse`'s). NaN where
    the mirror does not show the ray. Arrays are made read-only."""

    __slots__ = ("coefficients", "rotation", "well_conditioned")

    def __init__(self, coefficients: NDArray, rotation: NDArray, well_conditioned: NDArray):
        coefficients = np.ascontiguousarray(coefficients, dtype=np.float64)
        rotation = np.ascontiguousarray(rotation, dtype=np.complex128)
        well_conditioned = np.ascontiguousarray(well_conditioned, dtype=bool)
        if coefficients.shape != (3,) + rotation.shape or well_conditioned.shape != rotation.shape:
            raise PolnavError(f"StructuredInverse: coefficients {coefficients.shape} must be (3,) + the shape of "
                              f"rotation {rotation.shape} and well_conditioned {well_conditioned.shape}")
        for a in (coefficients, rotation, well_conditioned):
            a.setflags(write=False)
        self.coefficients, self.rotation, self.well_conditioned = coefficients, rotation, well_conditioned

    @property
    def shape(self) -> tuple[int, ...]:
        return self.rotation.shape

    def matrices(self) -> NDArray[np.float64]:
        """The equivalent per-sample ``T^-1`` ``S + (3, 3)``, the same numbers as
        :meth:`CatadioptricLens.stokes_transfer_inverse`'s; a view of a planar ``(3, 3) + S``
        array (contiguous per coefficient, as :func:`polnav.camera.camera.apply_per_sample` wants)."""
        a, b, c = self.coefficients
        co, si = self.rotation.real, -self.rotation.imag
        T = np.empty((3, 3) + self.shape)
        T[0, 0], T[0, 1], T[0, 2] = a, b * co, b * si
        T[1, 0], T[1, 1], T[1, 2] = b, a * co, a * si
        T[2, 0], T[2, 1], T[2, 2] = b * 0.0, -c * si, c * co
        return np.moveaxis(T, (0, 1), (-2, -1))

    def apply(self, reflected: ArrayLike, out: NDArray | None = None, chunk: int = 1 << 18) -> NDArray[np.float64]:
        """Reflected image-frame linear Stokes ``S + (3,)`` -> incident ones ``S + (3,)``: the same
        as ``apply_per_sample(T^-1, reflected)`` to rounding, on the thread pool (``chunk``
        samples a task, in cache-sized pieces). ``out`` (optional): a C-contiguous float64 array
        ``S + (3,)`` for the result; it may be ``reflected`` itself (in place, which saves the
        page faults of a new 3-plane array), but must not otherwise overlap it. NaN in, NaN out;
        the result is not masked by :attr:`well_conditioned`."""
        x = np.asarray(reflected)
        if x.shape != self.shape + (3,):
            raise PolnavError(f"reflected Stokes must have shape {self.shape + (3,)}, got {x.shape}")
        x = np.ascontiguousarray(x, dtype=np.float64)
        if out is None:
            out = np.empty(x.shape)
        elif (not isinstance(out, np.ndarray) or out.shape != x.shape or out.dtype != np.float64
              or not out.flags.c_contiguous or not out.flags.writeable):
            raise PolnavError(f"out must be a writeable C-contiguous float64 array of shape {x.shape}")
        elif (out is not x and np.may_share_memory(out, x)
              and out.__array_interface__["data"][0] != x.__array_interface__["data"][0]):
            raise PolnavError("out may be the reflected Stokes array itself, but must not otherwise overlap it")
        n = self.rotation.size
        if n:
            _apply_structured(self.coefficients.reshape(3, n), self.rotation.reshape(n), x.reshape(n, 3),
                              out.reshape(n, 3), chunk)
        return out


def _apply_structured(k: NDArray, w: NDArray, xf: NDArray, of: NDArray, block: int, chunk: int = 1 << 14) -> None:
    """``of = T^-1 xf`` row by row, ``(n, 3)`` C-contiguous (``of`` may be ``xf``): blocks of
    ``block`` rows on the thread pool, each in chunks of ``chunk`` rows that stay in L1/L2
    (1 complex and 6 real passes over each, no transposes)."""
    a, b, c = k
    xc = xf[:, 1:].view(np.complex128)[:, 0]  # t1 + i t2
    oc = of[:, 1:].view(np.complex128)[:, 0]

    def work(j0: int, j1: int) -> None:
        t0 = np.empty(min(chunk, j1 - j0))
        tmp = np.empty_like(t0)
        for i0 in range(j0, j1, chunk):
            i1 = min(i0 + chunk, j1)
            m = i1 - i0
            x0, p = t0[:m], tmp[:m]
            o = of[i0:i1]
            ai, bi = a[i0:i1], b[i0:i1]
            np.copyto(x0, xf[i0:i1, 0])  # contiguous (faster twice), and before an in-place out overwrites it
            np.multiply(w[i0:i1], xc[i0:i1], out=oc[i0:i1])  # u1 + i u2, in the s frame
            o[:, 2] *= c[i0:i1]                               # S2 = C' u2
            np.multiply(ai, x0, out=o[:, 0])                  # S0 = A' t0 + B' u1
            np.multiply(bi, o[:, 1], out=p)
            o[:, 0] += p
            o[:, 1] *= ai                                     # S1 = B' t0 + A' u1
            np.multiply(bi, x0, out=p)
            o[:, 1] += p

    map_chunks(work, len(w), block)
