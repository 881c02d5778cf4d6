"""Triply periodic level-set functions as trigonometric polynomials, evaluated separably.

A TPMS nodal approximation is a sum of terms ``coef · Π f_k(m_k · N · p_axis)`` with
``f ∈ {sin, cos}``. On one layer the part coordinates are affine in the pixel coordinates,
``p_k = a_k·x + b_k·y + c_k``, so by angle addition every factor is a sum of at most two outer
products of a row vector (function of y) and a column vector (function of x). A whole term is then
a small sum of outer products, and the layer is one matrix product ``U (H×r) @ V (r×W)`` with a
rank r of 3 (gyroid, vertical) to a few dozen: ~2 ms for a full-HD float32 layer instead of
~100 ms for per-pixel trigonometry (docs/slicing.md). Derivatives along x and y come from the same
vectors, which the anti-aliasing uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Factor = tuple[str, float, int]  # (function "sin"|"cos", integer frequency multiple m, axis 0..2)
Term = tuple[float, tuple[Factor, ...]]


@dataclass(frozen=True)
class TrigPolynomial:
    """``g(p) = Σ coef · Π f(m · N · p[axis])``; solid where ``g < C`` (network) ."""

    name: str
    terms: tuple[Term, ...]

    def evaluate(self, x: np.ndarray, y: np.ndarray, z: np.ndarray, n: float) -> np.ndarray:
        """Reference (naive) evaluation at broadcastable part coordinates in mm."""
        coords = (x, y, z)
        total = np.zeros(np.broadcast_shapes(np.shape(x), np.shape(y), np.shape(z)))
        for coef, factors in self.terms:
            prod = np.asarray(coef, dtype=np.float64)
            for fn, m, axis in factors:
                arg = m * n * coords[axis]
                prod = prod * (np.sin(arg) if fn == "sin" else np.cos(arg))
            total = total + prod
        return total

    def gradient(self, x: np.ndarray, y: np.ndarray, z: np.ndarray, n: float) -> np.ndarray:
        """Reference analytic gradient (3, ...) in part coordinates, per mm."""
        coords = (x, y, z)
        shape = np.broadcast_shapes(np.shape(x), np.shape(y), np.shape(z))
        grad = np.zeros((3, *shape))
        for coef, factors in self.terms:
            vals = []
            ders = []
            for fn, m, axis in factors:
                arg = m * n * coords[axis]
                if fn == "sin":
                    vals.append(np.sin(arg))
                    ders.append(m * n * np.cos(arg))
                else:
                    vals.append(np.cos(arg))
                    ders.append(-m * n * np.sin(arg))
            for i, (_fn, _m, axis) in enumerate(factors):
                part = np.asarray(coef * ders[i], dtype=np.float64)
                for j, v in enumerate(vals):
                    if j != i:
                        part = part * v
                grad[axis] = grad[axis] + part
        return grad


@dataclass
class SeparableLayer:
    """g on a pixel window as ``U @ V`` plus its x/y derivatives ``U @ V'`` and ``U' @ V``."""

    u: np.ndarray  # (H, r) functions of the row coordinate y
    v: np.ndarray  # (r, W) functions of the column coordinate x
    du: np.ndarray | None = None  # d/dy of u, per mm
    dv: np.ndarray | None = None  # d/dx of v, per mm

    def value(self) -> np.ndarray:
        return self.u @ self.v

    def grad_xy(self) -> tuple[np.ndarray, np.ndarray]:
        if self.du is None or self.dv is None:
            raise ValueError("derivatives were not requested")
        return self.u @ self.dv, self.du @ self.v


def separable_layer(
    poly: TrigPolynomial,
    n: float,
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    xs: np.ndarray,
    ys: np.ndarray,
    *,
    derivatives: bool = False,
    dtype: type = np.float32,
) -> SeparableLayer:
    """Decompose ``poly`` on the layer where part coordinate ``p_k = a_k·x + b_k·y + c_k``.

    ``xs`` (W,) and ``ys`` (H,) are the pixel-centre coordinates (mm) of the window's columns and
    rows. Trig arguments are formed in float64 (phase accuracy), the vectors stored in ``dtype``.
    """
    xs = np.asarray(xs, dtype=np.float64)
    ys = np.asarray(ys, dtype=np.float64)
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    drows: list[np.ndarray] = []
    dcols: list[np.ndarray] = []
    ones_r, ones_c = np.ones_like(ys), np.ones_like(xs)
    zeros_r, zeros_c = np.zeros_like(ys), np.zeros_like(xs)
    for coef, factors in poly.terms:
        # each term: list of (row, col, drow, dcol) rank-1 pieces (drow, dcol None unless
        # derivatives are asked: the product rule below is most of their cost)
        pieces = [(coef * ones_r, ones_c, zeros_r, zeros_c)]
        for fn, m, axis in factors:
            ka, kb, kc = m * n * a[axis], m * n * b[axis], m * n * c[axis]
            factor = _factor_pieces(fn, ka, kb, kc, xs, ys, derivatives)
            pieces = [_times(p, q, derivatives) for p in pieces for q in factor]
        for r, col, dr, dc in pieces:
            rows.append(r)
            cols.append(col)
            drows.append(dr)
            dcols.append(dc)
    u_mat, v_mat = np.stack(rows, axis=1).astype(dtype), np.stack(cols).astype(dtype)
    if not derivatives:
        return SeparableLayer(u_mat, v_mat)
    return SeparableLayer(
        u_mat,
        v_mat,
        np.stack(drows, axis=1).astype(dtype),
        np.stack(dcols, axis=0).astype(dtype),
    )


def _factor_pieces(
    fn: str, ka: float, kb: float, kc: float, xs: np.ndarray, ys: np.ndarray, derivatives: bool
) -> list[tuple]:
    """``fn(ka·x + kb·y + kc)`` (fn sin or cos) on the grid as rank-1 pieces (row over ys,
    col over xs, their derivatives in y and x, None unless asked)."""
    u = ka * xs  # column part of the argument
    v = kb * ys + kc  # row part (constant phase folded in)
    if kb == 0.0:  # a function of x alone (v is a constant phase): one column piece
        w = u + kc
        d = (np.zeros_like(ys), _dtrig(fn, ka, w)) if derivatives else (None, None)
        return [(np.ones_like(ys), np.sin(w) if fn == "sin" else np.cos(w), *d)]
    if ka == 0.0:  # a function of y alone: one row piece
        d = (_dtrig(fn, kb, v), np.zeros_like(xs)) if derivatives else (None, None)
        return [(np.sin(v) if fn == "sin" else np.cos(v), np.ones_like(xs), *d)]
    su, cu, sv, cv = np.sin(u), np.cos(u), np.sin(v), np.cos(v)
    # sin(u+v) = sv·cu + cv·su ; cos(u+v) = cv·cu − sv·su     (row ⊗ col)
    if fn == "sin":
        vals = [(sv, cu), (cv, su)]
        ders = [(kb * cv, -ka * su), (-kb * sv, ka * cu)] if derivatives else None
    else:
        vals = [(cv, cu), (-sv, su)]
        ders = [(-kb * sv, -ka * su), (-kb * cv, ka * cu)] if derivatives else None
    return [(*vv, *(ders[i] if ders else (None, None))) for i, vv in enumerate(vals)]


def _dtrig(fn: str, k: float, w: np.ndarray) -> np.ndarray:
    """d/dt of sin or cos(w) where w changes by k per unit t."""
    return k * np.cos(w) if fn == "sin" else -k * np.sin(w)


def _times(p: tuple, q: tuple, derivatives: bool) -> tuple:
    """The rank-1 piece p·q (row ⊗ col), with its derivatives by the product rule if asked."""
    r0, c0, dr0, dc0 = p
    r1, c1, dr1, dc1 = q
    if not derivatives:
        return r0 * r1, c0 * c1, None, None
    return r0 * r1, c0 * c1, dr0 * r1 + r0 * dr1, dc0 * c1 + c0 * dc1


def term(coef: float, *factors: Factor) -> Term:
    """One term ``coef · Π f(m · N · p[axis])`` of a :class:`TrigPolynomial`."""
    return (coef, tuple(factors))
