"""The clocks of a tlog: one system's boot clock across reboots, the receive stamps.

:class:`BootClock` maps a system's ``time_boot_ms`` / ``time_usec`` onto one continuous
clock and estimates the link latency from the receive stamps (:mod:`hexaid.io.tlog`,
module docstring, "Time"); :func:`valid_rx` masks implausible receive stamps.
"""

from __future__ import annotations

import numpy as np

from hexaid.errors import notice

__all__ = ["BootClock", "bin_minima", "valid_rx"]

_REBOOT_JUMP_S = 1.0
_JOIN_N = 20  # messages either side of a boot-segment break used to join the clocks
_RX_VALID_SPAN_S = 3 * 24 * 3600.0  # receive stamps further than this from the median are bad


class BootClock:
    """Maps one system's ``time_boot_ms`` / ``time_usec`` onto one continuous clock [s].

    Boot segments (reboots, wraps) are found in the (receive, boot) sequence; segment ``k``
    is shifted by the step of ``median(receive - boot)`` over the 20 messages either side of
    the break, so that all segments share the first segment's boot clock.
    """

    def __init__(self, seq: tuple[np.ndarray, np.ndarray], warnings: list[str]) -> None:
        rx = np.asarray(seq[0], dtype=np.float64)         # receive stamps [s]
        boot = np.asarray(seq[1], dtype=np.float64) * 1e-3  # time_boot_ms -> [s]
        self.starts_rx: list[float] = []
        self.shift_s: list[float] = [0.0]
        self.rx, self.boot = rx, boot
        if boot.size == 0:
            return
        breaks = [0]
        top = boot[0]
        run_max = np.maximum.accumulate(boot)   # `top` while no break has happened
        drop = boot[1:] < run_max[:-1] - _REBOOT_JUMP_S
        if not (drop[:-1] & drop[1:]).any() and not (drop.size and drop[-1]):
            loop_end = 1                        # no break anywhere: skip the loop
        else:
            loop_end = boot.size
        for i in range(1, loop_end):
            if (boot[i] < top - _REBOOT_JUMP_S and
                    (i + 1 >= boot.size or boot[i + 1] < top - _REBOOT_JUMP_S)):
                breaks.append(i)
                top = boot[i]
            else:
                top = max(top, boot[i])
        breaks.append(boot.size)
        d_all = rx - boot
        shift = 0.0
        for k in range(1, len(breaks) - 1):
            before = d_all[max(breaks[k - 1], breaks[k] - _JOIN_N):breaks[k]]
            after = d_all[breaks[k]:min(breaks[k + 1], breaks[k] + _JOIN_N)]
            before, after = before[np.isfinite(before)], after[np.isfinite(after)]
            if before.size and after.size:
                shift += float(np.median(after) - np.median(before))
            self.shift_s.append(shift)
        self.starts_rx = [float(rx[a]) for a in breaks[1:-1]]
        self.aligned = boot.copy()
        for k, (a, b) in enumerate(zip(breaks[:-1], breaks[1:], strict=True)):
            self.aligned[a:b] += self.shift_s[k]
        for k in range(1, len(self.starts_rx) + 1):
            prev_top = float(np.max(boot[breaks[k - 1]:breaks[k]]))
            kind = ("time_boot_ms wrapped (uint32 ms)" if prev_top > 4294967.296 - 60.0
                    else "vehicle clock went backwards (reboot?)")
            warnings.append(notice(
                "time-jump", f"{kind} at boot time {prev_top:.3f} s -> {boot[breaks[k]]:.3f} s; "
                f"the boot segments are joined on the receive clock (shift {self.shift_s[k]:.3f} s)",
                seconds=prev_top))

    def align(self, rx: np.ndarray, boot_s: np.ndarray) -> np.ndarray:
        """Boot times [s] of samples received at ``rx`` [s] onto the continuous clock."""
        if not self.starts_rx:
            return boot_s + self.shift_s[0]
        seg = np.searchsorted(np.asarray(self.starts_rx), rx, side="right")
        return boot_s + np.asarray(self.shift_s)[seg]

    def latency(self) -> dict[str, float]:
        """Receive-minus-boot statistics: link latency above the fastest message [s]."""
        if self.boot.size < 2:
            return {}
        d = self.rx - self.aligned
        ok = np.isfinite(d)
        if ok.sum() < 2:
            return {}
        if ok.all():
            rx = self.rx
        else:
            rx, d = self.rx[ok], d[ok]
        del ok
        px, py = bin_minima(rx, d, int(min(20, max(1, rx.size // 10))))
        if len(px) >= 2 and np.ptp(px) > 0:
            slope, icpt = np.polyfit(np.asarray(px) - px[0], py, 1)
        else:
            slope, icpt = 0.0, float(np.min(d))
        lat = icpt + slope * (rx - (px[0] if px else 0.0))      # the envelope, then
        np.subtract(d, lat, out=lat)                             # d - envelope, in place
        np.maximum(lat, 0.0, out=lat)
        return {"link_latency_s": float(np.median(lat)),
                "link_latency_p95_s": float(np.percentile(lat, 95)),
                "receive_minus_boot_s": float(np.median(d)),
                "receive_clock_drift_ppm": float(slope * 1e6)}


def bin_minima(rx: np.ndarray, d: np.ndarray, nbin: int,
                in_order: bool | None = None) -> tuple[list, list]:
    """``(rx[j], d[j])`` of the first minimum of ``d`` in each of ``nbin`` equal bins of
    ``rx`` [s] (empty bins skipped).  ``in_order``: ``rx`` is non-decreasing, so each bin
    is a slice (found by a search, no per-sample bin index); None: check it."""
    edges = np.linspace(rx.min(), rx.max(), nbin + 1)
    if in_order is None:
        in_order = bool(np.all(rx[1:] >= rx[:-1]))
    px, py = [], []
    if in_order:
        cut = [0, *np.searchsorted(rx, edges[1:-1], side="left").tolist(), rx.size]
        for a, b in zip(cut[:-1], cut[1:], strict=True):
            if b > a:
                j = a + int(np.argmin(d[a:b]))
                px.append(rx[j])
                py.append(d[j])
        return px, py
    idx = np.clip(np.searchsorted(edges, rx, side="right") - 1, 0, nbin - 1)
    for k in range(nbin):
        m = np.flatnonzero(idx == k)
        if m.size:
            j = m[np.argmin(d[m])]
            px.append(rx[j])
            py.append(d[j])
    return px, py


def valid_rx(rx: np.ndarray) -> np.ndarray:
    """Mask of plausible receive stamps (within 3 days of the median)."""
    ok = np.isfinite(rx)
    if ok.any():
        ok &= np.abs(rx - np.median(rx[ok])) <= _RX_VALID_SPAN_S
    return ok

