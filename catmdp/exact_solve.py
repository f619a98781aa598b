"""Exact solvers for exact MDPs: policy iteration, policy evaluation, certificates.

Strategy ("certify instead of search"):

1. Solve in float64 (``catmdp.solve.policy_iteration`` when available, else a small
   private vectorized policy iteration) to get a candidate policy.
2. Evaluate the candidate *exactly*: the policy system (I - gamma P_pi) v = r_pi is
   scaled row-wise to an integer system ``A x = b`` and solved by numeric-symbolic
   iterative refinement (dyadic lifting): a float64 solve gives ``y ~ A^-1 r``
   rounded to integers, the residual ``r - A y`` is computed *exactly* in wrapping
   int64 arithmetic (exact because the true residual is small), scaled by 2^d and
   fed back.  After K steps ``x = X / 2^(dK)`` up to a tiny known error; rational
   reconstruction (continued fractions, FLINT integers) recovers ``x = n / delta``,
   and ``A n == delta b`` is verified exactly in integer arithmetic, so no float
   step needs to be trusted.  The float solver is SuperLU for small systems; for
   large ones block back-substitution over the strongly connected components of P_pi
   with a deflated Neumann iteration per block (``_Neumann``: the k slowest
   eigenvalues projected out, rate gamma |lambda_(k+1)|), GMRES as a fallback.
   Reconstruction attempts are gated by an incremental continued-fraction probe of
   the first entry (``_ratrecon`` with ``state``).
   Systems whose integers do not fit the int64 fast path go to FLINT's dense
   Dixon solver (``fmpq_mat.solve(algorithm="dixon")``).
3. Check the exact Bellman optimality condition at every action with big-integer
   arithmetic on a common denominator; where it fails, run exact policy-improvement
   steps and go back to 2.  Terminates with a certified, exactly optimal policy.

Conventions as in ``catmdp.solve``: a state without actions is terminal (value 0,
policy -1); ties broken by the lowest action index; gamma an exact rational in [0, 1).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import exact as ex
from .errors import MDPValidationError, SolverError
from .mdp import MDP, _take_rows_data
from .solve import SolveResult

try:  # python-flint: fast big integers (GMP) and dense exact solvers
    import flint as _flint
except ImportError:  # pragma: no cover - python-flint is a dependency
    _flint = None  # type: ignore[assignment]

__all__ = ["certify_optimal", "evaluate_exact", "exact_optimal_actions", "policy_iteration_exact"]

_SPLU_MAX = 500  # lifting: SuperLU up to this many states, deflated Neumann / GMRES above
_PROBE_MARGIN = 64  # extra bits demanded of the first entry before a full reconstruction
_SMALL_CANDIDATE = 500  # float candidate: catmdp.solve.policy_iteration up to this size

try:  # the C++ kernel behind csr_array @ vector, without the per-call dispatch overhead
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec
except ImportError:  # pragma: no cover - private scipy API
    _csr_matvec = None


# ----------------------------------------------------------------- inputs


def _gamma(gamma) -> Fraction:
    if isinstance(gamma, (float, np.floating)):
        raise SolverError(f"exact solvers need an exact rational gamma, got float {gamma!r}; "
                          "pass Fraction(gamma) or a string like '19/20'")
    try:
        g = ex.to_fraction(gamma, "gamma")
    except MDPValidationError as exc:
        raise SolverError(str(exc)) from exc
    if not (0 <= g < 1):
        raise SolverError(f"gamma must satisfy 0 <= gamma < 1, got {g}")
    return g


def _check_exact(M: MDP) -> None:
    if not isinstance(M, MDP):
        raise SolverError(f"expected an MDP, got {type(M).__name__}")
    if not M.is_exact:
        raise SolverError("exact solvers need an exact MDP; convert with M.to_exact()")


def _check_policy(M: MDP, policy) -> np.ndarray:
    pol = np.asarray(policy)
    if pol.shape != (M.n_states,) or (pol.size and pol.dtype.kind not in "iu"):
        raise SolverError(f"policy must be {M.n_states} integer action indices, got "
                          f"shape {pol.shape} dtype {pol.dtype}")
    pol = pol.astype(np.int64)
    has = M.action_counts > 0
    bad = np.flatnonzero(~has & (pol != -1))
    if len(bad):
        raise SolverError(f"{M.state_name(int(bad[0]))} has no actions; its policy entry must be -1")
    s_act = np.flatnonzero(has)
    a = pol[s_act]
    bad = np.flatnonzero((a < 0) | (a >= M.n_actions))
    if len(bad):
        s = int(s_act[bad[0]])
        raise SolverError(f"policy at {M.state_name(s)}: {int(pol[s])} is not an action")
    bad = np.flatnonzero(M.psi[a] != s_act)
    if len(bad):
        s = int(s_act[bad[0]])
        raise SolverError(f"policy at {M.state_name(s)}: {M.action_name(int(pol[s]))} is not at this state")
    return pol


def _num_den(fracs: np.ndarray):
    """Numerators and denominators (object arrays of Python ints) of Fractions."""
    lst = fracs.tolist()
    num = np.empty(len(lst), dtype=object)
    den = np.empty(len(lst), dtype=object)
    num[:] = [f.numerator for f in lst]
    den[:] = [f.denominator for f in lst]
    return num, den


def _obj(x) -> np.ndarray:
    """int64 array -> object array of Python ints."""
    out = np.empty(len(x), dtype=object)
    out[:] = np.asarray(x).tolist()
    return out


# ---------------------------------------------------------------- fractions

if hasattr(Fraction, "_from_coprime_ints"):  # Python >= 3.12
    def _frac(n: int, d: int) -> Fraction:
        return Fraction._from_coprime_ints(n, d)  # type: ignore[attr-defined]
else:  # Python 3.11
    def _frac(n: int, d: int) -> Fraction:
        return Fraction(n, d, _normalize=False)  # type: ignore[call-overload]


def _reduced(nums, mults, D: int) -> np.ndarray:
    """Object array of Fractions nums[i] / (mults[i] D), mults small positive ints.

    Reduction without one big gcd per entry: every prime of gcd(n_i, m_i D) divides
    m_i or G = gcd(D, prod_i n_i mod D) (one big gcd), so the common factor is peeled
    off with gcds against the small number gcd(n_i, m_i G).
    """
    k = len(nums)
    out = np.empty(k, dtype=object)
    if _flint is None or D.bit_length() < 4000 or k < 8:
        for i, (n, c) in enumerate(zip(nums, mults)):
            d = c * D
            g = math.gcd(n, d)
            out[i] = _frac(n // g, d // g)
        return out
    F = _flint.fmpz
    Df = F(D)
    prod = F(1)
    for n in nums:  # converted twice rather than holding a second copy of every numerator
        prod = (prod * (F(n) % Df)) % Df
    G = prod.gcd(Df)
    for i, (n, c) in enumerate(zip(nums, mults)):
        n = F(n)
        if n == 0:
            out[i] = Fraction(0)
            continue
        K = G * c
        w = (n % K).gcd(K)
        a, b = n, Df * c
        while w != 1:
            f = a.gcd(b.gcd(w) if b.bit_length() > w.bit_length() else b)
            if f == 1:
                break
            a, b = a // f, b // f
        out[i] = _frac(int(a), int(b))
    return out


# ---------------------------------------------------------- policy systems


class _System:
    """The integer system A x = b of one policy on its non-terminal states.

    Row s (action a = pi(s), row denominator d_a, gamma = p/q, R(a) = rho/sigma):
    q d_a x_s - p sum_s' num(a, s') x_s' = q d_a rho (L / sigma), with L the lcm of
    the sigma; the values are v = x / L.  ``scale`` holds the row factors q d_a,
    so A = diag(scale) (I - gamma P_pi).
    """

    def __init__(self, M: MDP, pol: np.ndarray, g: Fraction):
        p, q = g.numerator, g.denominator
        has = M.action_counts > 0
        self.states = np.flatnonzero(has)
        m = len(self.states)
        self.m = m
        idx = np.full(M.n_states, -1, dtype=np.int64)
        idx[self.states] = np.arange(m)
        acts = pol[self.states]
        take = _take_rows_data(M.T.indptr, acts)
        cols = idx[M.T.indices[take]]
        nums = M.T_num[take]
        rows = np.repeat(np.arange(m, dtype=np.int64), np.diff(M.T.indptr)[acts])
        keep = cols >= 0
        den = M.T_den[acts]
        rho, sigma = _num_den(M.R_exact[acts])
        L = math.lcm(1, *sigma.tolist()) if m else 1
        self.L = L
        b_obj = _obj(den) * q * rho * (L // sigma) if m else np.zeros(0, dtype=object)
        self.b_obj = b_obj
        # int64 fast path: every entry and row sum of |A|, and b, well inside int64
        self.fits = bool(m == 0 or (int(den.max()) * (p + q) < 2**40
                                    and max(abs(int(v)) for v in b_obj) < 2**61))
        self.rows, self.cols, self.nums = rows[keep], cols[keep], nums[keep]
        self.p, self.q, self.den = p, q, den
        if self.fits:
            diag = sp.csr_array((q * den, (np.arange(m), np.arange(m))), shape=(m, m))
            off = sp.csr_array((-p * self.nums, (self.rows, self.cols)), shape=(m, m))
            A = (diag + off).tocsr()
            A.sum_duplicates()
            A.sort_indices()
            self.A = A.astype(np.int64)
            self.b = np.asarray(b_obj.tolist(), dtype=np.int64)
            self.scale = (q * den).astype(np.int64)

    def dense_fmpz(self):
        """(fmpz_mat A, fmpz_mat b) with arbitrary-size integer entries."""
        m, p, q = self.m, self.p, self.q
        A = [[0] * m for _ in range(m)]
        for i in range(m):
            A[i][i] = q * int(self.den[i])
        for r, c, v in zip(self.rows.tolist(), self.cols.tolist(), self.nums.tolist()):
            A[r][c] -= p * v
        return _flint.fmpz_mat(A), _flint.fmpz_mat([[int(v)] for v in self.b_obj])

    def check(self, n_obj: np.ndarray, delta: int) -> bool:
        """Exact check of A n == delta b (Python integers, vectorized over entries)."""
        m = self.m
        if m == 0:
            return True
        indptr = np.searchsorted(self.rows, np.arange(m + 1))
        qden = _obj(self.den) * self.q
        for lo in range(0, m, _CHUNK):
            hi = min(m, lo + _CHUNK)
            contrib = _seg_dot(n_obj, indptr, self.cols, self.nums, lo, hi)
            if not np.all(qden[lo:hi] * n_obj[lo:hi] - self.p * contrib == self.b_obj[lo:hi] * delta):
                return False
        return True


class _FloatSolver:
    """Approximate float64 solves with A = diag(scale) (I - gamma P).

    Small systems: one SuperLU factorization reused for every solve.  Large systems:
    block back-substitution over the strongly connected components of P (at most
    ``_MAX_BLOCKS``; sinks first), each block by a Perron-deflated Neumann iteration
    (``_Neumann``) or SuperLU when small; GMRES / SuperLU on the whole system when
    that does not apply or does not converge fast enough.
    """

    def __init__(self, A: sp.csr_array, scale: np.ndarray, gamma: float):
        self.inv_scale = 1.0 / scale.astype(np.float64)
        B = sp.csr_array(sp.diags_array(self.inv_scale) @ A.astype(np.float64))
        self.B = B
        m = B.shape[0]
        self.lu = None
        self.blocks = None
        self.stats = {"neumann_iterations": 0, "neumann_fallbacks": 0, "blocks": 0}
        if m <= _SPLU_MAX:
            self.lu = spla.splu(B.tocsc())
        elif 0 < gamma:
            self.blocks = _Blocks.build(B, gamma)
            if self.blocks is not None:
                self.stats["blocks"] = len(self.blocks.order)

    def solve(self, r: np.ndarray) -> np.ndarray:
        rhs = r * self.inv_scale
        if self.lu is not None:
            return self.lu.solve(rhs)
        if self.blocks is not None:
            x, its = self.blocks.solve(rhs)
            self.stats["neumann_iterations"] += its
            if x is not None:
                return x
            self.stats["neumann_fallbacks"] += 1
            if self.stats["neumann_fallbacks"] > 3:  # it does not suit this system
                self.blocks = None
        x, info = spla.gmres(self.B, rhs, rtol=1e-14, atol=0.0, restart=40, maxiter=20)
        if info != 0:  # GMRES struggled: fall back to a direct solve
            self.lu = spla.splu(self.B.tocsc())
            return self.lu.solve(rhs)
        return x


_MAX_BLOCKS = 64  # block back-substitution only over this many strongly connected components


class _Blocks:
    """(I - gamma P) x = c by back-substitution over the strongly connected components
    of P in reverse topological order: x_B solves (I - gamma P_BB) x_B = c_B + gamma
    P_B,later x_later.  The full residual is then the stack of the block residuals."""

    def __init__(self, order, solvers, couple):
        self.order, self.solvers, self.couple = order, solvers, couple

    @classmethod
    def build(cls, B, gamma: float):
        from scipy.sparse.csgraph import connected_components

        m = B.shape[0]
        P = sp.csr_array((sp.eye_array(m, format="csr") - B) * (1.0 / gamma))
        P.eliminate_zeros()
        nb, lab = connected_components(P, directed=True, connection="strong")
        if nb > _MAX_BLOCKS:
            return None
        rows = np.repeat(np.arange(m), np.diff(P.indptr))
        lr, lc = lab[rows], lab[P.indices]
        cross = lr != lc
        deps: dict[int, set] = {b: set() for b in range(nb)}
        for u, v in set(zip(lr[cross].tolist(), lc[cross].tolist())):
            deps[u].add(v)  # block u needs block v first
        order: list[int] = []
        done: set[int] = set()
        while len(order) < nb:  # Kahn, sinks first
            ready = [b for b in range(nb) if b not in done and deps[b] <= done]
            if not ready:  # pragma: no cover - the condensation is acyclic
                return None
            order += ready
            done.update(ready)
        solvers, couple = [], []
        for b in order:
            idx = np.flatnonzero(lab == b)
            Pb = sp.csr_array(P[idx])
            PBB = sp.csr_array(Pb[:, idx])
            if len(idx) <= _SPLU_MAX:
                Ab = sp.csc_array(sp.eye_array(len(idx), format="csc") - gamma * PBB)
                solvers.append(_LU(spla.splu(Ab)))
            else:
                nm = _Neumann.build(PBB, gamma)
                if nm is None:
                    return None
                solvers.append(nm)
            inside = lab[Pb.indices] == b  # couplings: the entries leaving the block
            Pb.data[inside] = 0.0
            Pb.eliminate_zeros()
            couple.append((idx, sp.csr_array(Pb * gamma) if Pb.nnz else None))
        return cls(order, solvers, couple)

    def solve(self, c: np.ndarray):
        if len(self.solvers) == 1:
            return self.solvers[0].solve(c)
        x = np.zeros(len(c))
        its = 0
        for solver, (idx, gPout) in zip(self.solvers, self.couple):
            rhs = c[idx] if gPout is None else c[idx] + gPout @ x
            xb, k = solver.solve(rhs)
            its += k
            if xb is None:
                return None, its
            x[idx] = xb
        return x, its


class _LU:
    def __init__(self, lu):
        self.lu = lu

    def solve(self, c):
        return self.lu.solve(c), 0


class _Neumann:
    """(I - gamma P) x = c for a nonnegative P (spectral radius <= 1) by a deflated
    Neumann (Richardson) iteration.

    Z, W: real bases of the right and left invariant subspaces of P for its k largest
    eigenvalues (ARPACK; k chosen by a cost model, usually 1: the Perron pair).  With
    the residual rho = c - (I - gamma P) x, one step is a coarse correction
    x += Z y, y = (W^T A Z)^-1 W^T rho (A = I - gamma P), then x += rho.  The error maps
    to gamma P (I - Z (W^T A Z)^-1 W^T A) e, which removes the k slow eigenvalues: it
    contracts at rate gamma |lambda_(k+1)| instead of gamma (for k = 1 and a stochastic
    P this is x += rho + gamma / (1 - gamma) (pi . rho) 1 with pi the stationary
    distribution).  Measured |lambda_2| ~ 0.48 on the benchmark's random MDPs (~1.1 bits
    per sparse matvec); on zig-zag composites the glued components give a few
    eigenvalues near 1, which k > 1 removes.  The fixed point is exact whatever the
    accuracy of Z, W (the correction is a function of the residual), and every solve
    is only a candidate for the exact residual check, so poor eigenvectors can only
    cost speed; a stalling solve returns None.
    """

    def __init__(self, P, gamma, Z, W):
        self.gamma = gamma
        self.gP = sp.csr_array(P * gamma)
        self.gP.sort_indices()
        self._buf = np.zeros(P.shape[0])
        self.Z = np.ascontiguousarray(Z)
        self.AZ = np.ascontiguousarray(Z - self.gP @ Z)
        self.WT = np.ascontiguousarray(W.T)
        Mc = self.WT @ self.AZ
        self.Minv = np.linalg.inv(Mc)
        self.k = Z.shape[1]

    def _gPx(self, x):
        """gamma P x (the buffer is reused: consume the result before the next call)."""
        gP = self.gP
        if _csr_matvec is None or gP.indices.dtype != gP.indptr.dtype:
            return gP @ x
        y = self._buf
        y[:] = 0.0
        _csr_matvec(gP.shape[0], gP.shape[1], gP.indptr, gP.indices, gP.data, x, y)
        return y

    @staticmethod
    def _eig(P, k):
        """Eigenpairs of the k largest |lambda| (fewer if ARPACK does not converge)."""
        m = P.shape[0]
        try:
            # deterministic start, not exactly 1 (an eigenvector when P is stochastic)
            v0 = 1.0 + 0.01 * np.sin(np.arange(m, dtype=np.float64))
            vals, vecs = spla.eigs(P, k=k, which="LM", tol=1e-10, maxiter=max(300, 20 * k), v0=v0)
        except spla.ArpackNoConvergence as exc:
            vals, vecs = exc.eigenvalues, exc.eigenvectors
        order = np.lexsort((-vals.imag, -np.round(np.abs(vals), 9)))
        return vals[order], vecs[:, order]

    @staticmethod
    def _real_basis(vals, vecs, k):
        cols = []
        for j in range(k):
            v = vecs[:, j]
            if abs(vals[j].imag) <= 1e-12 * max(1.0, abs(vals[j])):
                cols.append(v.real)
            elif vals[j].imag > 0:
                cols += [v.real, v.imag]
        return np.column_stack(cols) if cols else None

    @classmethod
    def build(cls, P, gamma: float, kmax: int = 6):
        m = P.shape[0]
        K = min(kmax, m - 2)
        if K < 1:
            return None
        rv, rV = cls._eig(P, K)
        lv, lV = cls._eig(sp.csr_array(P.T), K)
        n = min(len(rv), len(lv))
        if n == 0:
            return None
        mods = np.abs(rv[:n])
        # cost model: bits per iteration -log2(gamma |lambda_(k+1)|) over the work of one
        # iteration (one sparse matvec, a few vector passes, 3 m k for the coarse step)
        best, best_k = -np.inf, 0
        for k in range(1, n + 1):
            nxt = mods[k] if k < n else mods[n - 1]
            if k < n and mods[k - 1] - mods[k] <= 1e-7:
                continue  # would split a conjugate pair / a cluster
            if not np.allclose(rv[:k], lv[:k], atol=1e-7):
                continue  # left and right spectra disagree: unreliable
            gain = -np.log2(max(gamma * nxt, 1e-300))
            cost = P.nnz + 6 * m + 3 * m * k
            if gain / cost > best:
                best, best_k = gain / cost, k
        if best_k == 0:
            return None
        Z = cls._real_basis(rv, rV, best_k)
        W = cls._real_basis(lv, lV, best_k)
        if Z is None or W is None or Z.shape != W.shape:
            return None
        try:
            return cls(P, gamma, Z, W)
        except np.linalg.LinAlgError:
            return None

    def solve(self, c: np.ndarray, max_iter: int = 200):
        g, Z, AZ, WT, Minv = self.gamma, self.Z, self.AZ, self.WT, self.Minv
        cmax = float(np.abs(c).max(initial=0.0))
        y = Minv @ (WT @ c)
        x = Z @ y
        x += c - AZ @ y
        # stop when the float residual is below the rounding error of the integer
        # candidate (|A| row sums ~ (1 + gamma) scale), or at float precision
        tol = max(0.25, cmax * 2.0**-44 / (1.0 - g))
        last = np.inf
        for it in range(1, max_iter + 1):
            rho = self._gPx(x) + c
            rho -= x
            rmax = max(float(rho.max(initial=0.0)), -float(rho.min(initial=0.0)))
            if rmax <= tol:
                return x, it
            if it > 8 and rmax > 0.9 * last:
                return None, it
            last = rmax
            y = Minv @ (WT @ rho)
            x += Z @ y
            rho -= AZ @ y
            x += rho
        return None, max_iter


def _ratrecon(T: int, M: int, tol: int, state: dict | None = None, margin: int = 0):
    """A rational a/c with |T/2^M - a/c| <= tol/2^M and 4 tol c^2 2^margin <= 2^M, or None.

    Such a rational is unique; it is a convergent of T/2^M (continued fractions,
    GMP integers).  Returns (a, c) with c > 0.

    ``state`` (a dict, empty at first) makes successive calls on ever better
    approximations of the same number incremental: the call records the prefix of
    partial quotients shared by *every* number within 2 tol / 2^M of T / 2^M (so by
    the unknown limit and by all later, more accurate approximations) and the next
    call resumes the Euclidean algorithm there.  Remainder identity: with convergents
    p_j / q_j, r_j = (-1)^j (q_j T - p_j 2^M); the quotients through j-1 are the same
    for all T' with |T' - T| <= w as soon as r_j >= q_j w (r_j decreases, q_j grows).
    A convergent of the shared prefix is at least w / 2^M from T / 2^M, so it is not
    the answer: skipping it loses nothing.

    ``margin`` > 0 demands margin extra bits: with margin = 0 a random real has such a
    convergent with probability ~10% (a partial quotient >~ 4 where q ~ 2^(M/2)), with
    margin = 64 only if a partial quotient is >~ 2^64.
    """
    F = _flint.fmpz if _flint is not None else int
    Tf, twoM = F(T), F(1) << M
    tol_f = F(tol)
    Meff = M - margin
    cmax_bits = (Meff - tol.bit_length() - 2) // 2 + 1
    need = Meff - tol.bit_length() - 2
    lim = twoM >> margin
    p0, p1, q0, q1, sgn = F(0), F(1), F(1), F(0), -1  # (p_{j-1}, p_j, q_{j-1}, q_j), (-1)^j, j = -1
    num, den = Tf, twoM
    if state:
        p0, p1, q0, q1, sgn = state["pq"]
        num = -sgn * (q0 * Tf - p0 * twoM)  # r_{j-1}
        den = sgn * (q1 * Tf - p1 * twoM)   # r_j
        if not (0 <= den < num):  # not a continuation (should not happen): start over
            p0, p1, q0, q1, sgn = F(0), F(1), F(1), F(0), -1
            num, den = Tf, twoM
    w = 2 * tol_f + 1
    reliable = state is not None
    saved = (p0, p1, q0, q1, sgn)

    def close(pp, qq):
        return abs(Tf * qq - pp * twoM) <= tol_f * qq and 4 * tol_f * qq * qq <= lim

    def finish(result):
        if state is not None:
            state["pq"] = saved
        return result

    while den != 0:
        a, rem = divmod(num, den)
        prev = (p0, p1, q0, q1, sgn)
        p0, p1 = p1, a * p1 + p0
        q0, q1 = q1, a * q1 + q0
        sgn = -sgn
        num, den = den, rem
        if reliable:
            if rem >= q1 * w:  # r_j >= q_j w: quotients through j-1 are shared
                saved = prev
            else:
                reliable = False
        b0 = q0.bit_length()
        if b0 > cmax_bits:
            return finish(None)
        # |T/2^M - p0/q0| > 1 / (2 q0 q1): p0/q0 can be close only once q0 q1 >~ 2^M / tol
        if b0 and b0 + q1.bit_length() + 2 >= need and close(p0, q0):
            return finish((int(p0), int(q0)))
    if q1.bit_length() <= cmax_bits and close(p1, q1):
        return finish((int(p1), int(q1)))
    return finish(None)


def _reconstruct(X: list, M: int, E: int, sysm: _System, first=None):
    """Common-denominator reconstruction of x ~ X / 2^M (error <= E / 2^M), verified.

    ``first``: the result of ``_ratrecon(X[0], M, E)`` when already known."""
    F = _flint.fmpz if _flint is not None else int
    delta = F(1)
    nums: list = [None] * len(X)
    half = F(1) << (M - 1) if M > 0 else F(0)
    twoM = F(1) << M
    factors = []
    for i, xi in enumerate(X):
        T = delta * F(xi)
        ni = (T + half) >> M if M > 0 else T
        if abs(T - ni * twoM) <= delta * E:
            nums[i] = ni
            continue
        rr = first if (i == 0 and first is not None) else _ratrecon(int(T), M, int(delta) * E)
        if rr is None:
            return None
        a, c = rr
        delta = delta * c
        factors.append((i, c))
        nums[i] = F(a)
        # earlier entries: multiply by c (done lazily below)
    # apply the lazily recorded denominator factors to earlier entries
    if factors:
        mult = F(1)
        fi = len(factors) - 1
        for i in range(len(X) - 1, -1, -1):
            nums[i] = nums[i] * mult
            while fi >= 0 and factors[fi][0] == i:
                mult = mult * factors[fi][1]
                fi -= 1
    n_obj = np.empty(len(X), dtype=object)
    n_obj[:] = [int(v) for v in nums]
    d = int(delta)
    if not sysm.check(n_obj, d):
        return None
    return n_obj, d


def _hadamard_bits(A: sp.csr_array) -> float:
    sq = np.asarray(A.multiply(A).sum(axis=1)).ravel().astype(np.float64)
    return float(0.5 * np.log2(sq).sum()) + 1.0


def _dyadic_solve(sysm: _System, stats: dict):
    """Exact A x = b by iterative refinement with exact int64 residuals (see module doc).

    Returns (n, delta): x = n / delta with n an object array of Python ints.
    """
    A, b, m = sysm.A, sysm.b, sysm.m
    anorm = int(np.max(np.bincount(np.repeat(np.arange(m), np.diff(A.indptr)),
                                   weights=np.abs(A.data).astype(np.float64), minlength=m)))
    d = min(32, 8 * ((62 - anorm.bit_length() - 4) // 8))
    if d < 8:
        return None
    limit = 1 << (62 - d)
    Au = A.astype(np.uint64)
    Af = A.astype(np.float64)
    fs = _FloatSolver(A, sysm.scale, sysm.p / sysm.q)
    # ||A^-1||_inf <= 1 / ((1 - gamma) min(q d_a)) = 1 / ((q - p) min d_a)
    inv_den = (sysm.q - sysm.p) * int(sysm.den.min())
    H = _hadamard_bits(Af)
    mask = np.int64((1 << d) - 1)
    nbytes = d // 8
    cap = 1024
    dig = np.zeros((cap, m), dtype=np.uint32)
    top = np.zeros(m, dtype=np.int64)
    P = 0
    cur = np.zeros(m, dtype=np.int64)
    r = b.copy()
    next_try = 256
    cf: dict = {}  # incremental continued-fraction state of the first entry
    solves = 0
    tries = 0
    last_max = None
    stalls = 0
    while True:
        x = fs.solve(r.astype(np.float64))
        solves += 1
        if not np.all(np.abs(x) < 2.0**62):
            return None
        y = np.rint(x).astype(np.int64)
        Ay = (Au @ y.view(np.uint64)).view(np.int64)
        e = (r.view(np.uint64) - Ay.view(np.uint64)).view(np.int64)  # exact: wraps mod 2^64
        ef = r.astype(np.float64) - Af @ y.astype(np.float64)
        if np.max(np.abs(e.astype(np.float64) - ef), initial=0.0) > 2.0**40:
            return None  # the true residual left int64: give up the fast path
        cur += y
        emax = int(np.max(np.abs(e), initial=0))
        if emax < limit:
            # finalize digit P = cur (carry-normalized into base 2^d)
            if P == cap:
                cap *= 2
                dig2 = np.zeros((cap, m), dtype=np.uint32)
                dig2[:P] = dig[:P]
                dig = dig2
            dig[P] = (cur & mask).astype(np.uint32)
            c = cur >> d
            k = P - 1
            nz = np.flatnonzero(c)
            while len(nz) and k >= 0:
                t = dig[k, nz].astype(np.int64) + c[nz]
                dig[k, nz] = (t & mask).astype(np.uint32)
                c[nz] = t >> d
                nz = nz[c[nz] != 0]
                k -= 1
            if len(nz):
                top[nz] += c[nz]
            P += 1
            cur[:] = 0
            r = e << d
            stalls = 0
        else:
            if last_max is not None and emax >= last_max:
                stalls += 1
                if stalls > 3:
                    return None
            r = e
        last_max = emax
        done = emax == 0
        Mbits = d * (P - 1)
        rmax = int(np.max(np.abs(r), initial=0))
        E = (rmax >> d) // inv_den + 2  # |A^-1 r| / 2^d, rounded up
        guaranteed = Mbits >= 2 * H + E.bit_length() + 8
        if P >= 1 and (done or Mbits >= next_try or guaranteed):
            tries += 1
            # cheap probe first: the first entry alone (its denominator is usually
            # already the common one); only then assemble and reconstruct everything
            ok, first = (True, None) if (done or guaranteed) else _probe(dig, top, P, d, nbytes, Mbits, E, cf)
            if not ok:
                res = None
            else:
                X = _assemble(dig, top, P, d, nbytes)
                res = _reconstruct(X, Mbits, E, sysm, first)
            if res is not None:
                stats.update(lift_solves=solves, lift_bits=Mbits, reconstruct_tries=tries, digit_bits=d,
                             **fs.stats)
                return res
            if guaranteed:
                raise SolverError("internal: rational reconstruction failed within the Hadamard bound")
            # probes are incremental (cheap): try often once near the Hadamard bound
            next_try = Mbits * 2 if Mbits * 2 < H else Mbits + max(256, int(H / 128))


def _probe(dig, top, P, d, nbytes, Mbits, E, cf: dict):
    """Could reconstruction succeed at this precision?  (False, None) when the first
    entry has no reconstruction (so the full one would fail too); else (True, its
    reconstruction or None).  Incremental across calls through ``cf``."""
    X0 = _assemble(dig, top, P, d, nbytes, cols=[0])[0]
    if Mbits <= 0:
        return True, None
    n0 = (X0 + (1 << (Mbits - 1))) >> Mbits
    if abs(X0 - (n0 << Mbits)) <= E:
        return True, None
    rr = _ratrecon(X0, Mbits, E, cf, margin=_PROBE_MARGIN)
    return rr is not None, rr


def _assemble(dig, top, P, d, nbytes, cols=None) -> list:
    """Python ints X_i = top_i 2^(dP) + sum_k dig[k, i] 2^(d (P-1-k)) (i in cols, default all)."""
    if cols is not None:
        dig, top = dig[:, cols], top[cols]
    block = np.ascontiguousarray(dig[P - 1 :: -1].T) if P else np.zeros((len(top), 0), np.uint32)
    if nbytes == 4:
        raw = block
    else:
        raw = block.view(np.uint8).reshape(block.shape[0], P, 4)[:, :, :nbytes]
    out = []
    shift = d * P
    tl = top.tolist()
    for i in range(block.shape[0]):
        v = int.from_bytes(raw[i].tobytes(), "little")
        if tl[i]:
            v += tl[i] << shift
        out.append(v)
    return out


def _flint_solve(sysm: _System):
    A, b = sysm.dense_fmpz()
    X = _flint.fmpq_mat(A).solve(_flint.fmpq_mat(b), algorithm="dixon")  # type: ignore[call-arg]
    vals = [X[i, 0] for i in range(sysm.m)]
    delta = _flint.fmpz(1)
    for v in vals:
        delta = delta.lcm(v.q)
    n_obj = np.empty(sysm.m, dtype=object)
    n_obj[:] = [int(v.p * (delta // v.q)) for v in vals]
    return n_obj, int(delta)


def _solve_system(sysm: _System, stats: dict):
    """Exact solution of one policy system: (n, D) with x / L = n / D."""
    res = None
    if sysm.m == 0:
        return np.zeros(0, dtype=object), 1
    if sysm.fits:
        res = _dyadic_solve(sysm, stats)
    if res is None:
        stats["fallback"] = "flint-dixon"
        res = _flint_solve(sysm)
        if not sysm.check(*res):  # pragma: no cover - FLINT is exact
            raise SolverError("internal: exact solve failed verification")
    n_sys, delta = res
    return n_sys, delta * sysm.L


def _policy_values(M: MDP, pol: np.ndarray, g: Fraction, stats: dict):
    """Exact values of a policy on all states as (n over common denominator D)."""
    sysm = _System(M, pol, g)
    n_sys, D = _solve_system(sysm, stats)
    n_all = np.empty(M.n_states, dtype=object)
    n_all[:] = 0
    n_all[sysm.states] = n_sys
    return n_all, D


# ------------------------------------------------------------ Bellman checks


_CHUNK = 4096  # rows per chunk of big-integer work (bounded temporaries, reused memory)


def _seg_dot(vals: np.ndarray, indptr: np.ndarray, indices: np.ndarray, coef: np.ndarray,
             lo: int, hi: int) -> np.ndarray:
    """Object array: sum_k coef[k] vals[indices[k]] over each row lo..hi-1 of a CSR pattern."""
    out = np.empty(hi - lo, dtype=object)
    out[:] = 0
    e0, e1 = int(indptr[lo]), int(indptr[hi])
    if e1 > e0:
        prod = vals[indices[e0:e1]] * _obj(coef[e0:e1])
        starts = indptr[lo:hi] - e0
        ne = np.flatnonzero(np.diff(indptr[lo:hi + 1]) > 0)
        out[ne] = np.add.reduceat(prod, starts[ne])
    return out


def _bellman(M: MDP, n_all: np.ndarray, D: int, g: Fraction):
    """For every action: numerator numQ and small multiplier mult of Q(a) = numQ / (mult D),
    and G(a) with sign(G) = sign(Q(a) - v(psi a)) (G / (mult D) = Q(a) - v(psi a)).

    Values v = n_all / D.  numQ = rho q d D + sigma p S, mult = sigma q d, S = sum num v*D.
    Processed in chunks of actions: one big temporary per entry at a time (measured:
    materializing all products at once is ~5x slower at 3,500 states, page faults).
    """
    p, q = g.numerator, g.denominator
    T = M.T
    nA = M.n_actions
    rho, sigma = _num_den(M.R_exact)
    d = _obj(M.T_den)
    numQ = np.empty(nA, dtype=object)
    G = np.empty(nA, dtype=object)
    mult = sigma * d * q
    for lo in range(0, nA, _CHUNK):
        hi = min(nA, lo + _CHUNK)
        S = _seg_dot(n_all, T.indptr, T.indices, M.T_num, lo, hi)
        nq = (rho[lo:hi] * d[lo:hi] * q) * D + (sigma[lo:hi] * p) * S
        numQ[lo:hi] = nq
        G[lo:hi] = nq - mult[lo:hi] * n_all[M.psi[lo:hi]]
    return numQ, mult, G


def _state_masks(M: MDP, G: np.ndarray):
    """(above, tie) per action: Q(a) > v(s), Q(a) == v(s)."""
    above = np.asarray(G > 0, dtype=bool) if len(G) else np.zeros(0, bool)
    tie = np.asarray(G == 0, dtype=bool) if len(G) else np.zeros(0, bool)
    return above, tie


def _seg_any(M: MDP, mask: np.ndarray) -> np.ndarray:
    return np.bincount(M.psi[mask], minlength=M.n_states) > 0


def _first_true(M: MDP, mask: np.ndarray) -> np.ndarray:
    """Per state, the lowest action index where mask holds, else -1."""
    big = np.iinfo(np.int64).max
    cand = np.where(mask, np.arange(M.n_actions), big)
    out = np.full(M.n_states, big, dtype=np.int64)
    np.minimum.at(out, M.psi, cand)
    out[out == big] = -1
    return out


# ------------------------------------------------------------------ public


def evaluate_exact(M: MDP, policy, gamma) -> SolveResult:
    """Exact value of a deterministic policy: the solution of (I - gamma P_pi) v = r_pi.

    ``values`` and ``Q`` are object arrays of ``Fraction``; ``Q(a) = R(a) + gamma T(a) v``.
    """
    _check_exact(M)
    g = _gamma(gamma)
    pol = _check_policy(M, policy)
    stats: dict = {}
    n_all, D = _policy_values(M, pol, g, stats)
    numQ, denQ, G = _bellman(M, n_all, D, g)
    values = _reduced(n_all.tolist(), [1] * M.n_states, D)
    Q = _q_fractions(M, values, numQ, G, D, g)
    return SolveResult(values, Q, pol, 1, 0.0, 0.0, "exact evaluation", exact=True)


def _q_fractions(M, values, numQ, G, D, g):
    Q = np.empty(M.n_actions, dtype=object)
    tie = np.flatnonzero(np.asarray(G == 0, dtype=bool)) if M.n_actions else np.zeros(0, np.int64)
    Q[tie] = values[M.psi[tie]]
    rest = np.setdiff1d(np.arange(M.n_actions), tie)
    if len(rest):
        _, sigma = _num_den(M.R_exact[rest])
        mults = (sigma * _obj(M.T_den[rest]) * g.denominator).tolist()
        Q[rest] = _reduced(numQ[rest].tolist(), mults, D)
    return Q


def _common_denominator(values: np.ndarray):
    """(n, D) with values == n / D, D the lcm of the denominators."""
    D = 1
    F = _flint.fmpz if _flint is not None else int
    Df = F(1)
    fr = [ex.to_fraction(v, f"value of state {i}") for i, v in enumerate(values)]
    for f in fr:
        den = f.denominator
        if den != 1 and Df % den != 0:
            Df = Df.lcm(F(den)) if _flint is not None else math.lcm(Df, den)
    D = int(Df)
    n = np.empty(len(fr), dtype=object)
    n[:] = [f.numerator * (D // f.denominator) for f in fr]
    return n, D


def _exact_values(M: MDP, values, gamma):
    """Checked inputs of the exact Bellman helpers: (gamma, values as objects, integer
    numerators over their common denominator, that denominator)."""
    _check_exact(M)
    g = _gamma(gamma)
    vals = np.asarray(values, dtype=object)
    if vals.shape != (M.n_states,):
        raise SolverError(f"values must have one entry per state ({M.n_states}), got shape {vals.shape}")
    n_all, D = _common_denominator(vals)
    return g, vals, n_all, D


def _exact_q(M: MDP, values, gamma) -> np.ndarray:
    """Q(a) = R(a) + gamma sum_s' T(a)(s') v(s') for every action, as reduced Fractions.

    Integer arithmetic on one common denominator (no Fraction arithmetic per term):
    the same path as the certificate.  ``values``: exact rationals, one per state.
    """
    g, vals, n_all, D = _exact_values(M, values, gamma)
    numQ, _, G = _bellman(M, n_all, D, g)
    fr = np.empty(M.n_states, dtype=object)
    fr[:] = [ex.to_fraction(v) for v in vals.tolist()]
    return _q_fractions(M, fr, numQ, G, D, g)


def _exact_q_argmax(M: MDP, values, gamma) -> np.ndarray:
    """The exact argmax sets of Q(a) = R(a) + gamma T(a) v (bool per action), from the
    integers Q(a) = numQ(a) / (mult(a) D) without building reduced Fractions: a float
    prefilter (correctly rounded, so every exact maximizer has the state's largest
    float), then exact cross-multiplied comparisons among the candidates."""
    g, vals, n_all, D = _exact_values(M, values, gamma)
    numQ, mult, _ = _bellman(M, n_all, D, g)
    nq, ml = numQ.tolist(), mult.tolist()
    Qf = np.array([n / (c * D) for n, c in zip(nq, ml)], dtype=np.float64)
    return _argmax_mask(M, Qf, lambda a, b: nq[a] * ml[b] > nq[b] * ml[a],
                        lambda a, b: nq[a] * ml[b] == nq[b] * ml[a])


def _argmax_mask(M: MDP, Qf: np.ndarray, greater, equal) -> np.ndarray:
    """Exact argmax mask over actions from a monotone float image ``Qf`` of Q (every exact
    maximizer has its state's largest float) and exact comparisons ``greater(a, b)``,
    ``equal(a, b)`` between actions, made only among those candidates."""
    mask = np.zeros(M.n_actions, dtype=bool)
    if M.n_actions == 0:
        return mask
    fmax = np.full(M.n_states, -np.inf)
    np.maximum.at(fmax, M.psi, Qf)
    cand = np.flatnonzero(Qf == fmax[M.psi]).tolist()
    best: dict = {}
    for a in cand:
        s = int(M.psi[a])
        if s not in best or greater(a, best[s]):
            best[s] = a
    for a in cand:
        mask[a] = equal(a, best[int(M.psi[a])])
    return mask


def _max_gap(a, b):
    """(max_i a_i - b_i, the first index attaining it) of two vectors of exact rationals.
    Empty: (0, -1).

    Float prefilter (float() of a Fraction is correctly rounded: the float differences
    are within 4 ulps of the exact ones), then exact Fraction differences only for the
    candidates near the float maximum: a big-by-big product costs ~27 ms at 243,000
    bits, so one per entry would take minutes at 10,000 states."""
    if len(a) == 0:
        return Fraction(0), -1
    fa = [ex.to_fraction(x) for x in np.asarray(a, dtype=object).tolist()]
    fb = [ex.to_fraction(x) for x in np.asarray(b, dtype=object).tolist()]
    try:
        xa = np.array([float(x) for x in fa])
        xb = np.array([float(x) for x in fb])
        ok = bool(np.all(np.isfinite(xa)) and np.all(np.isfinite(xb)))
    except OverflowError:
        ok = False
    if ok:
        d = xa - xb
        slack = 1e-12 * (1.0 + float(np.max(np.abs(xa))) + float(np.max(np.abs(xb))))
        cand = np.flatnonzero(d >= float(d.max()) - slack).tolist()
    else:
        cand = list(range(len(fa)))
    best, k = None, -1
    for i in cand:  # increasing order: the first exact maximizer wins
        g = fa[i] - fb[i]
        if best is None or g > best:
            best, k = g, i
    return best, k


def certify_optimal(M: MDP, values, gamma):
    """Exact Bellman optimality check: v(s) == max_{a at s} R(a) + gamma sum T(a)(s') v(s').

    Terminal states must have value 0.  Returns (ok, offending states as int64 array).
    """
    g, vals, n_all, D = _exact_values(M, values, gamma)
    _, _, G = _bellman(M, n_all, D, g)
    above, tie = _state_masks(M, G)
    has = M.action_counts > 0
    bad = _seg_any(M, above) | (has & ~_seg_any(M, tie))
    bad |= ~has & np.asarray(n_all != 0, dtype=bool)
    off = np.flatnonzero(bad)
    return len(off) == 0, off


def exact_optimal_actions(M: MDP, Q) -> np.ndarray:
    """Boolean mask over actions: Q(a) attains the exact maximum of Q over the actions at psi(a).

    Float prefilter: float() of a rational is correctly rounded, hence monotone, so every
    exact maximizer has its state's largest float; only those candidates (usually one or
    two per state) are compared exactly.  Values beyond float range are compared exactly.
    """
    Qo = np.asarray(Q, dtype=object)
    if Qo.shape != (M.n_actions,):
        raise SolverError(f"Q must have one entry per action ({M.n_actions}), got shape {Qo.shape}")
    fr = [v if isinstance(v, Fraction) else ex.to_fraction(v, f"Q of action {a}")
          for a, v in enumerate(Qo.tolist())]
    try:
        Qf = np.array([float(v) for v in fr], dtype=np.float64)
    except OverflowError:
        Qf = np.zeros(M.n_actions)  # no prefilter: every action is a candidate
    return _argmax_mask(M, Qf, lambda a, b: fr[a] > fr[b], lambda a, b: fr[a] == fr[b])


def _float_candidate(M: MDP, g: Fraction) -> np.ndarray:
    """Candidate policy from a float solve: ``catmdp.solve.policy_iteration`` on small
    MDPs; above ``_SMALL_CANDIDATE`` states the private GMRES-based policy iteration
    (measured under load: 0.76 s at 1,000 states, 0.25 s at 10,000 states where
    ``solve.policy_iteration`` took 27 s at 3,000 and had not finished in 4 min at 10,000)."""
    if M.n_states > _SMALL_CANDIDATE:
        return _float_policy_iteration(M, float(g))
    from .solve import policy_iteration

    try:
        return np.asarray(policy_iteration(M.to_float(), float(g)).policy, dtype=np.int64)
    except Exception:  # noqa: BLE001 - any float-side problem: use the private solver
        return _float_policy_iteration(M, float(g))


def _float_policy_iteration(M: MDP, gamma: float, max_iter: int = 200) -> np.ndarray:
    """Minimal vectorized float policy iteration (candidate generation only)."""
    n = M.n_states
    has = M.action_counts > 0
    Qmax = np.full(n, -np.inf)
    np.maximum.at(Qmax, M.psi, M.R)
    pol = _first_true(M, M.R >= Qmax[M.psi])
    states = np.flatnonzero(has)
    v = np.zeros(n)
    for _ in range(max_iter):
        acts = pol[states]
        P = M.T[acts][:, states] if len(states) else sp.csr_array((0, 0))
        A = sp.csr_array(sp.eye_array(len(states)) - gamma * P)
        if len(states) <= _SPLU_MAX:
            vs = spla.splu(A.tocsc()).solve(M.R[acts]) if len(states) else np.zeros(0)
        else:
            vs, _ = spla.gmres(A, M.R[acts], x0=v[states], rtol=1e-13, atol=0.0, restart=40, maxiter=50)
        v = np.zeros(n)
        v[states] = vs
        Q = M.R + gamma * (M.T @ v)
        best = np.full(n, -np.inf)
        np.maximum.at(best, M.psi, Q)
        tol = 1e-12 * (1.0 + np.abs(np.where(has, best, 0.0)))  # no inf - inf at terminal states
        cur_q = np.full(n, -np.inf)
        cur_q[states] = Q[acts]
        improve = has & (best > cur_q + tol)
        if not improve.any():
            break
        newpol = _first_true(M, Q >= best[M.psi] - tol[M.psi])
        pol = np.where(improve, newpol, pol)
    return pol


def policy_iteration_exact(M: MDP, gamma, warm_start=None) -> SolveResult:
    """Exactly optimal values, Q and policy (lowest action index among exact ties).

    ``warm_start``: an initial policy (skips the float solve).  The result is
    certified: values satisfy the exact Bellman optimality equation.
    """
    _check_exact(M)
    g = _gamma(gamma)
    if warm_start is None:
        pol = _float_candidate(M, g)
    else:
        ws = np.asarray(warm_start)
        if ws.dtype.kind in "fO":  # state values (floats or Fractions): start from their greedy policy
            v = np.array([float(x) for x in ws.ravel()], dtype=np.float64)
            if v.shape != (M.n_states,):
                raise SolverError(f"warm start must have one entry per state ({M.n_states})")
            Qf = M.R + float(g) * (M.T @ v)
            best = np.full(M.n_states, -np.inf)
            np.maximum.at(best, M.psi, Qf)
            pol = _first_true(M, Qf >= best[M.psi])
        else:
            pol = ws
    pol = _check_policy(M, pol)
    n_all, D, numQ, G, tie, it = _pi_core(M, pol, g)
    values = _reduced(n_all.tolist(), [1] * M.n_states, D)
    Q = _q_fractions(M, values, numQ, G, D, g)
    final = _first_true(M, tie)
    method = "exact policy iteration (float candidate, exact certificate)"
    return SolveResult(values, Q, final, it, 0.0, 0.0, method, exact=True, backups=it * M.n_actions)


def _pi_core(M: MDP, pol: np.ndarray, g: Fraction):
    """Exact policy iteration from ``pol`` until the exact certificate holds.

    Returns (n_all, D, numQ, G, tie, iterations): v* = n_all / D, and tie marks the
    actions with Q(a) == v*(psi a), i.e. the exact argmax sets."""
    it = 0
    stats: dict = {}
    while True:
        it += 1
        n_all, D = _policy_values(M, pol, g, stats)
        numQ, denQ, G = _bellman(M, n_all, D, g)
        above, tie = _state_masks(M, G)
        off = np.flatnonzero(_seg_any(M, above))
        if len(off) == 0:
            return n_all, D, numQ, G, tie, it
        # exact improvement at offending states: argmax of Q, lowest index among ties.
        # Q(a) - v(s) = G(a) / (denQ(a) D); compare these gaps exactly per state.
        newpol = pol.copy()
        for s in off.tolist():
            best_a = -1
            for a in M.actions_at(s).tolist():
                if best_a < 0 or G[a] * denQ[best_a] > G[best_a] * denQ[a]:  # denQ: the small multipliers
                    best_a = a
            newpol[s] = best_a
        pol = newpol


class _Optimal:
    """v*, the optimal policy (lowest index among ties) and the exact argmax sets, without
    the Q fractions (for callers that need only these: ``catmdp.theorem3``)."""

    __slots__ = ("values", "policy", "opt_mask")

    def __init__(self, values, policy, opt_mask):
        self.values, self.policy, self.opt_mask = values, policy, opt_mask


def _optimal_no_q(M: MDP, gamma) -> _Optimal:
    """``policy_iteration_exact`` without building Q: same values and policy; opt_mask is
    what ``exact_optimal_actions(M, Q)`` would return."""
    _check_exact(M)
    g = _gamma(gamma)
    pol = _check_policy(M, _float_candidate(M, g))
    n_all, D, _, _, tie, _ = _pi_core(M, pol, g)
    values = _reduced(n_all.tolist(), [1] * M.n_states, D)
    return _Optimal(values, _first_true(M, tie), np.asarray(tie, dtype=bool))


def _evaluate_values(M: MDP, policy, gamma) -> np.ndarray:
    """``evaluate_exact(M, policy, gamma).values`` without building Q."""
    _check_exact(M)
    g = _gamma(gamma)
    pol = _check_policy(M, policy)
    n_all, D = _policy_values(M, pol, g, {})
    return _reduced(n_all.tolist(), [1] * M.n_states, D)
