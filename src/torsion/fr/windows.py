"""One stepped-sine point on each timebase: its excitation, settling, window, divergence guard, estimate.

The sweep machine (:class:`torsion.fr.sweep.SweepMachine`) opens one window
per point (a :class:`PointSpec` from the schedule) and hands it the point's
samples, j = 0, 1, ... since the point started, tau the point's time (stamps):

    w.closes_at(tau)       stamps: the first sample past the window closes the point (w.finish())
    w.excite(j, tau)       the excitation at that sample (also w.rate, w.accel); w.phase says
                           settling or measuring
    w.add(j, tau, u, y)    the response pair of that sample; returns the PointEstimate when the
                           window is complete (samples), raises WindowAbort when a guard trips
    w.remaining(j, tau)    samples left in the point (for the ETA)

:class:`SampleWindow` (timebase ``samples``, a uniform grid): the excitation
is A sin(w j dt); after ``settle_samples`` (adaptive: below) it collects N
samples holding exactly P periods and estimates them with
:func:`torsion.fr.lockin.estimate_point`. The divergence guard compares each
excitation period's output peak (about the point's first output) with the
first period's. Adaptive settling (``plan.settle_tol`` > 0, settling of at
least two periods): at the end of the planned settling the response of the
last two periods is compared (:func:`settled_change`: per period, offset + cos + sin fitted by
least squares at a subset of its samples, :func:`ring_change`); while it changes by more than
``settle_tol`` settling goes on one period at a time, up to ``max_settle_s``
(:func:`settle_search`).

A SampleWindow also takes blocks from a source that can produce any window of
a point at once (``seekable``, e.g. the closed-form block simulation
:mod:`torsion.fr.blocksim`): ``want()`` names the samples [start, stop) it
needs next (the two periods before a settling candidate, then the
measurement window), ``add_block(start, u, y)`` takes them; settling is then
searched period by period up to a bound, then by doubling and bisection
(slow loops would otherwise cost one evaluation per period), and the
divergence guard is not evaluated (a linear loop's poles say it directly).

:class:`StampWindow` (timebase ``stamps``, samples at the times they were
taken, e.g. the rig): the excitation is A sin(w tau); the point settles for
``settle_s`` seconds and is measured over the samples whose tau falls in the
next P periods in seconds; it closes at the first sample past them and is
estimated by :func:`torsion.fr.lockin.estimate_point_t`. The divergence guard
works per period of time (its reference is the first period in which the
output moved). No adaptive settling. Plausibility instead of an exact
period: a window whose median sample time is outside a factor ``dt_factor``
of the nominal ``dt_s``, or whose frequency is at or above pi / median dt,
aborts the sweep.

A new timebase is one more class with these methods, picked by
``SweepPlan.timebase`` in ``SweepMachine.__init__``. A new excitation (a
chirp, a multisine) is one more window class whose ``excite`` produces it and
whose ``add`` returns its estimate when its window is complete; the schedule
(:mod:`torsion.fr.schedule`) hands out its specs. Neither touches the
machine's guards, events or progress.
"""
from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Generator
from typing import Any

import numpy as np

from torsion.fr.lockin import PointEstimate, estimate_point, estimate_point_t
from torsion.fr.plan import PointSpec, SweepPlan

#: Stamps timebase: an interval between two samples longer than this many periods and than GAP_S is a
#: fault (no sample: e.g. an encoder port gone; a missed cycle or a host's stall of a few periods is the
#: rig's normal jitter): torsion.fr.sweep measures the point again, torsion.fr.offline marks it.
GAP_PERIODS = 5.0
GAP_S = 0.1


def gap_limit_s(dt_s: float) -> float:
    """The longest interval between two samples of period ``dt_s`` (nominal or median) that is not a fault, s."""
    return max(GAP_PERIODS * dt_s, GAP_S)


class WindowAbort(Exception):
    """A window's guard tripped; the message says why (the machine aborts the sweep with it)."""


def test_offsets(period: int) -> np.ndarray:
    """The samples the settled test fits, as offsets into the two periods before a settling
    candidate: every max(1, period // 2000)-th sample of each period (the fit of an offset plus a
    sinusoid is exact on any subset of its samples)."""
    first = np.arange(0, period, max(1, period // 2000))
    return np.concatenate([first, period + first])


def ring_change(u: np.ndarray, y: np.ndarray, base: int, size: int, off: np.ndarray, w_rad_s: float,
                dt_s: float) -> float:
    """The settled test, the one function the sweep machine runs it with (in the interpreter, or
    compiled in torsion.kernel's sample loop): relative change |G1 - G0| / |G1| of G = Y/U between
    two consecutive periods (inf when it cannot be told), from u and y at the offsets ``off``
    (:func:`test_offsets`: the first period's, then the second's), the sample at offset o being
    u[(base + o) % size] (size 0: u[p] for the p-th offset).

    Per period, x ~ c + a cos(w dt o) + b sin(w dt o) is fitted by least squares (exact for an
    offset plus a sinusoid on any subset of a period's samples) through its 3 x 3 normal
    equations, solved by Cramer's rule (over a whole period the columns are nearly orthogonal, the
    system well conditioned); X = a - j b. A period with too few distinct phases cannot tell: inf."""
    wdt = w_rad_s * dt_s
    half = len(off) // 2
    n = float(half)
    g = np.zeros(4)
    for i in range(2):
        sc = ss = scc = sss = scs = 0.0
        su = suc = sus = sy = syc = sys_ = 0.0
        for p in range(i * half, (i + 1) * half):
            ph = wdt * off[p]
            c, s = math.cos(ph), math.sin(ph)
            k = (base + off[p]) % size if size > 0 else p
            vu, vy = u[k], y[k]
            sc += c
            ss += s
            scc += c * c
            sss += s * s
            scs += c * s
            su += vu
            suc += vu * c
            sus += vu * s
            sy += vy
            syc += vy * c
            sys_ += vy * s
        det = n * (scc * sss - scs * scs) - sc * (sc * sss - scs * ss) + ss * (sc * scs - scc * ss)
        if not abs(det) > 1e-12 * n * n * n:
            return math.inf
        # a, b of each signal (Cramer's rule: the sums replace the second and third columns)
        ua = (n * (suc * sss - scs * sus) - su * (sc * sss - scs * ss) + ss * (sc * sus - suc * ss)) / det
        ub = (n * (scc * sus - suc * scs) - sc * (sc * sus - suc * ss) + su * (sc * scs - scc * ss)) / det
        ya = (n * (syc * sss - scs * sys_) - sy * (sc * sss - scs * ss) + ss * (sc * sys_ - syc * ss)) / det
        yb = (n * (scc * sys_ - syc * scs) - sc * (sc * sys_ - syc * ss) + sy * (sc * scs - scc * ss)) / det
        ur, ui, yr, yi = ua, -ub, ya, -yb
        den = ur * ur + ui * ui
        if not den > 0:
            return math.inf
        g[2 * i] = (yr * ur + yi * ui) / den
        g[2 * i + 1] = (yi * ur - yr * ui) / den
    mag1 = math.sqrt(g[2] * g[2] + g[3] * g[3])
    if not mag1 > 0:
        return math.inf
    d = math.sqrt((g[2] - g[0]) ** 2 + (g[3] - g[1]) ** 2) / mag1
    return d if math.isfinite(d) else math.inf


def _ring_change() -> Any:
    """:func:`ring_change` compiled when the compiled sample loop is already loaded in this process
    (a simulation), else in the interpreter (a node); the same numbers either way."""
    k = sys.modules.get("torsion.kernel.loop")
    return ring_change if k is None else k.ring_change


def settled_change(u: np.ndarray, y: np.ndarray, w_rad_s: float, dt_s: float, period: int) -> float:
    """:func:`ring_change` of u and y given at the :func:`test_offsets` (``period``) of two periods."""
    return float(_ring_change()(np.ascontiguousarray(u, float), np.ascontiguousarray(y, float), 0, 0,
                                test_offsets(period), float(w_rad_s), float(dt_s)))


def settle_search(n_max: int, n_lin: int | None = None) -> Generator[int, bool, int]:
    """Coroutine over the number n of extra settling periods: yields the n to test next, is sent
    whether the response had settled there, returns the n chosen (the first that settled, else
    n_max). Sequential sources (``n_lin`` None): n = 0, 1, 2, ... Seekable sources: so up to
    ``n_lin``, then doubling and bisection (the change decays with the transients)."""
    lin = n_max if n_lin is None else min(n_max, n_lin)
    for n in range(lin + 1):
        if (yield n):
            return n
    if lin >= n_max:
        return n_max
    lo, hi = lin, min(2 * lin, n_max)
    while hi < n_max:
        if (yield hi):
            break
        lo, hi = hi, min(2 * hi, n_max)
    else:
        if not (yield n_max):
            return n_max
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if (yield mid):
            hi = mid
        else:
            lo = mid
    return hi


def max_extra_periods(settle_samples: int, period: int, dt_s: float, max_settle_s: float) -> int:
    """The most extra periods adaptive settling may add: settling stays within max_settle_s."""
    n = max(0, int((max_settle_s / dt_s - settle_samples) // period))
    while n > 0 and (settle_samples + n * period) * dt_s > max_settle_s:
        n -= 1
    while (settle_samples + (n + 1) * period) * dt_s <= max_settle_s:
        n += 1
    return n


class SampleWindow:
    """One point on the uniform timebase; see the module docstring."""

    def __init__(self, spec: PointSpec, plan: SweepPlan, *, seekable: bool = False) -> None:
        self.spec, self.plan = spec, plan
        self.value = self.rate = self.accel = 0.0
        self.period = max(1, int(round(2 * math.pi / (spec.w_rad_s * spec.dt_s))))
        self.settle0 = self.settle = spec.settle_samples
        self.phase = "measuring" if spec.settle_samples == 0 else "settling"
        self._u = np.empty(spec.measure_samples)
        self._y = np.empty(spec.measure_samples)
        self._y0 = 0.0
        self._period_peak = 0.0
        self._first_peak: float | None = None
        self._search: Generator[int, bool, int] | None = None
        self._n, self._n_max = 0, 0
        self._test = test_offsets(self.period)
        two = 2 * self.period
        if plan.settle_tol > 0 and spec.settle_samples >= two:
            n_max = max_extra_periods(spec.settle_samples, self.period, spec.dt_s, plan.max_settle_s)
            self._n_max = n_max
            n_lin = min(n_max, max(16, 500_000 // two)) if seekable else None
            self._search = settle_search(n_max, n_lin)
            self._n = next(self._search)
        # sequential: ring buffer of the last two periods of settling, for the settled test
        self._su = np.empty(two if self._search is not None and not seekable else 0)
        self._sy = np.empty(self._su.size)

    # --- sample by sample ---------------------------------------------------------
    def closes_at(self, tau: float | None) -> bool:
        return False

    def excite(self, j: int, tau: float | None = None) -> float:
        p = self.spec
        if j == self.settle:
            self.phase = "measuring"
        ph = p.w_rad_s * j * p.dt_s
        self.value = p.amplitude * math.sin(ph)
        self.rate = p.amplitude * p.w_rad_s * math.cos(ph)
        self.accel = -p.w_rad_s * p.w_rad_s * self.value
        return self.value

    def add(self, j: int, tau: float | None, u: float, y: float) -> PointEstimate | None:
        # Divergence: peak of |y - y(point start)| per excitation period.
        if j == 0:
            self._y0 = y
        self._period_peak = max(self._period_peak, abs(y - self._y0))
        if (j + 1) % self.period == 0:
            if self._first_peak is None:
                self._first_peak = max(self._period_peak, 1e-300)
            elif self._period_peak > self.plan.divergence_growth * self._first_peak:
                raise WindowAbort(f"diverging: output peak {self._period_peak:.6g} grew more than "
                                  f"{self.plan.divergence_growth:g} x its first period's {self._first_peak:.6g}")
            self._period_peak = 0.0
        if j < self.settle:
            if self._su.size:
                size = self._su.size
                self._su[j % size] = u
                self._sy[j % size] = y
                if j == self.settle - 1:
                    self._tested(_ring_change()(self._su, self._sy, j + 1 - size, size, self._test,
                                                self.spec.w_rad_s, self.spec.dt_s))
            return None
        i = j - self.settle
        self._u[i] = u
        self._y[i] = y
        if i == self.spec.measure_samples - 1:
            return self._estimate(self._u, self._y)
        return None

    def remaining(self, j: int, tau: float | None = None) -> float:
        return self.spec.total_samples - j

    def finish(self) -> PointEstimate:
        raise RuntimeError("a SampleWindow completes in add()")

    # --- runs of samples (the compiled sample loop, torsion.kernel) ----------------------
    def run_length(self, j: int) -> int:
        """Samples from j on (j's excitation given) that need no decision of the machine in between:
        to the end of the measurement window, or while settling to the end of settling: the
        planned one, or with the settled test running the longest it may become (the sample loop
        runs the test itself and stops where it decides)."""
        if j >= self.settle:
            return self.settle + self.spec.measure_samples - j
        if self._search is not None and self._su.size:
            return self.settle0 + self._n_max * self.period - j
        return self.settle - j

    def search_state(self) -> tuple[int, int, int, int]:
        """(end of settling now, extra periods n, the most extra periods, 1 while the sequential
        settled test runs) for the sample loop."""
        searching = self._search is not None and self._su.size > 0
        return self.settle, self._n if searching else 0, self._n_max, int(searching)

    def divergence_state(self) -> np.ndarray:
        """[y0, this period's peak, the first period's peak (NaN: none yet)] of the divergence guard."""
        return np.array([self._y0, self._period_peak, math.nan if self._first_peak is None else self._first_peak])

    def add_run(self, j0: int, u: np.ndarray, y: np.ndarray, divergence: np.ndarray,
                search: tuple[int, int] | None = None) -> PointEstimate | None:
        """:meth:`add` for samples j0 .. j0 + n - 1 (within :meth:`run_length` of j0) that tripped no
        guard, as the sample loop left the window's state after them: the divergence guard's
        (``divergence``), the settling rings (its own arrays, written in place) and, while the
        settled test ran, ``search`` = (extra periods n, still searching 0/1)."""
        n = u.size
        self._y0, self._period_peak = float(divergence[0]), float(divergence[1])
        self._first_peak = None if math.isnan(divergence[2]) else float(divergence[2])
        if j0 < self.settle:
            if search is not None and self._search is not None:
                extra, still = search
                if still:                       # the coroutine where the loop left it: n tests failed
                    if extra != self._n:
                        g = settle_search(self._n_max)
                        next(g)
                        for _ in range(extra):
                            g.send(False)
                        self._search, self._n = g, extra
                        self.settle = self.settle0 + extra * self.period
                else:
                    self._search.close()
                    self._n, self._search = extra, None
                    self.settle = self.settle0 + extra * self.period
                    if self.settle != self.spec.settle_samples:
                        self.spec = dataclasses.replace(self.spec, settle_samples=self.settle)
            return None
        i0 = j0 - self.settle
        self._u[i0:i0 + n] = u
        self._y[i0:i0 + n] = y
        if i0 + n == self.spec.measure_samples:
            return self._estimate(self._u, self._y)
        return None

    # --- blocks ---------------------------------------------------------------------
    def want(self) -> tuple[int, int, np.ndarray]:
        """The point's span [start, stop) needed next and the samples of it: the settled test's
        (:func:`test_offsets`) or the whole measurement window."""
        if self._search is not None:
            start = self.settle0 + self._n * self.period - 2 * self.period
            return start, start + 2 * self.period, start + self._test
        self.phase = "measuring"
        stop = self.settle + self.spec.measure_samples
        return self.settle, stop, np.arange(self.settle, stop)

    def add_block(self, start: int, u: np.ndarray, y: np.ndarray) -> PointEstimate | None:
        if self._search is not None:
            self._tested(settled_change(u, y, self.spec.w_rad_s, self.spec.dt_s, self.period))
            return None
        return self._estimate(u, y)

    # --------------------------------------------------------------------------------
    def _tested(self, change: float) -> None:
        """The settled test at the current candidate: on to the next one, or settling is decided."""
        assert self._search is not None, "the settled test runs while a search is open"
        try:
            self._n = self._search.send(change <= self.plan.settle_tol)
        except StopIteration as stop:
            self._n, self._search = stop.value, None
        self.settle = self.settle0 + self._n * self.period
        if self.settle != self.spec.settle_samples:
            self.spec = dataclasses.replace(self.spec, settle_samples=self.settle)

    def _estimate(self, u: np.ndarray, y: np.ndarray) -> PointEstimate:
        p = self.spec
        return estimate_point(u, y, p.w_rad_s, p.dt_s, p.periods)


class StampWindow:
    """One point on the stamp timebase; see the module docstring."""

    def __init__(self, spec: PointSpec, plan: SweepPlan) -> None:
        self.spec, self.plan = spec, plan
        self.value = self.rate = self.accel = 0.0
        self.t_end = spec.settle_s + spec.periods * 2 * math.pi / spec.w_rad_s
        self.phase = "measuring" if spec.settle_samples == 0 else "settling"
        self._tl: list[float] = []
        self._ul: list[float] = []
        self._yl: list[float] = []
        self._period_i, self._fed = 0, False
        self._y0 = 0.0
        self._period_peak = 0.0
        self._first_peak: float | None = None

    def closes_at(self, tau: float | None) -> bool:
        assert tau is not None, "a stamp window needs the sample's time"
        return self.phase == "measuring" and tau >= self.t_end

    def excite(self, j: int, tau: float | None = None) -> float:
        assert tau is not None, "a stamp window needs the sample's time"
        p = self.spec
        if self.phase == "settling" and tau >= p.settle_s:
            self.phase = "measuring"
        ph = p.w_rad_s * tau
        self.value = p.amplitude * math.sin(ph)
        self.rate = p.amplitude * p.w_rad_s * math.cos(ph)
        self.accel = -p.w_rad_s * p.w_rad_s * self.value
        return self.value

    def add(self, j: int, tau: float | None, u: float, y: float) -> None:
        assert tau is not None, "a stamp window needs the sample's time"
        p = self.spec
        if not self._fed:
            self._fed, self._y0 = True, y
        per = int(tau * p.w_rad_s / (2 * math.pi))
        if per != self._period_i:
            if self._first_peak is None:
                # the reference is the first period in which the output moved at all (a quantized
                # rig position may not change a count while the drive comes up)
                self._first_peak = self._period_peak if self._period_peak > 0 else None
            elif self._period_peak > self.plan.divergence_growth * self._first_peak:
                raise WindowAbort(f"diverging: output peak {self._period_peak:.6g} grew more than "
                                  f"{self.plan.divergence_growth:g} x its first period's {self._first_peak:.6g}")
            self._period_i, self._period_peak = per, 0.0
        self._period_peak = max(self._period_peak, abs(y - self._y0))
        if self.phase == "measuring":
            self._tl.append(tau)
            self._ul.append(u)
            self._yl.append(y)
        return None

    def remaining(self, j: int, tau: float | None = None) -> float:
        assert tau is not None, "a stamp window needs the sample's time"
        return self.spec.total_samples - tau / self.spec.dt_s

    def finish(self) -> PointEstimate:
        p, plan = self.spec, self.plan
        t = np.array(self._tl)
        if t.size < 6:
            raise WindowAbort(f"only {t.size} samples in the {p.periods}-period window")
        dt_med = float(np.median(np.diff(t)))
        f = plan.dt_factor
        if not (plan.dt_s / f <= dt_med <= plan.dt_s * f):
            raise WindowAbort(f"median sample time {dt_med:.6g} s in the window is not within a factor {f:g} "
                              f"of the nominal {plan.dt_s:g} s")
        if p.w_rad_s >= math.pi / dt_med:
            raise WindowAbort(f"w = {p.w_rad_s:.6g} rad/s is at or above the achieved Nyquist frequency "
                              f"pi / median dt = {math.pi / dt_med:.6g} rad/s")
        return estimate_point_t(t, np.array(self._ul), np.array(self._yl), p.w_rad_s, p.periods)


__all__ = ["GAP_PERIODS", "GAP_S", "gap_limit_s", "SampleWindow", "StampWindow", "WindowAbort", "settled_change",
           "settle_search", "max_extra_periods",
           "test_offsets"]
