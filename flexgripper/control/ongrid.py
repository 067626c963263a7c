"""A read recording placed on the uniform grid of identification (:func:`on_grid`, for
:func:`flexgripper.control.recorded.load_recording`): each sample's slot, the force held
over each slot, the rest position, and the slots where the device starts again from rest
after a reset."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..recording.timeline import (REPORT_LAG, Grid, command_slots, fit_grid, held_index,
                                  stamped_slots)
from ..validate import time_step

if TYPE_CHECKING:
    from .recorded import Recorded

__all__ = ["OnGrid", "on_grid", "unplaced_note"]


@dataclass(frozen=True)
class OnGrid:
    """A recording on the uniform grid: y [slot] (NaN in gaps) from its rest position, the
    force u [slot] held over each slot, and how each command and sample was placed."""

    grid: Grid
    t: np.ndarray                # [s] from the first slot
    y: np.ndarray
    u: np.ndarray                # [N]
    rest: float                  # [N] force before the first command
    origin: float                # point C's rest position
    origin_samples: int          # how many samples its mean is over
    command_slot: np.ndarray     # first slot each command (file order) acts over
    clock: str
    notes: list
    starts: tuple = ()           # slots the device starts again from rest at (its resets)
    placed: int = 0              # resets that start them (two may start one)
    unplaced: int = 0            # resets whose diagnostics do not say after which sample
    stamps: np.ndarray | None = None   # [ns] header stamp of each slot's sample (-1: none)
    leads: dict | None = None    # start slot -> [(s before it, force [N])] held since reset


def on_grid(rec: Recorded, dt: float | None = None, rest_force: float | None = None) -> OnGrid:
    """:func:`load_recording`'s placing of a read recording on its grid (see there)."""
    tl, pt, where = rec.timeline, rec.topics["point"], rec.where
    why = f" (the recording is damaged: {'; '.join(rec.damage)})" if rec.damage else ""
    if rec.force.size == 0:
        raise InputError([f"{rec.topics['force']}: no (finite) force command in the "
                          f"recording{why}"], where=where)
    if rec.y.size < 3:
        raise InputError([f"{pt}: {rec.y.size} point-C sample(s); need at least 3{why}"],
                         where=where)
    op = np.argsort(tl.sample_log_ns, kind="stable")
    op = op[np.isfinite(rec.y[op])]
    nonfinite = rec.y.size - op.size
    if op.size < 3:
        raise InputError([f"{pt}: fewer than 3 finite point-C samples"], where=where)
    if dt is not None:
        time_step(dt, "dt", "sampling period")
    grid = fit_grid(tl.sample_ns[op], dt, pt, where)
    n, k = grid.n, grid.slot
    y = np.full(n, np.nan)
    y[k[grid.kept]] = rec.y[op][grid.kept]
    stamps = np.full(n, -1, dtype=np.int64)
    stamps[k[grid.kept]] = tl.sample_stamp_ns[op][grid.kept]
    oc = np.argsort(tl.command_log_ns, kind="stable")
    slots = np.empty(oc.size, dtype=np.int64)
    slots[oc] = command_slots(grid, tl.sample_log_ns[op], tl.command_log_ns[oc])
    rest = 0.0 if rest_force is None else float(rest_force)
    u, clock, held_idx = _held_force(rec, grid, op, oc, slots, rest)
    placed, unplaced = _rest_starts(rec, grid, op, oc, u, held_idx)
    starts = tuple(sorted({s for s, _ in placed}))
    leads = _leads(rec, grid, op, placed)
    origin, n_origin = _origin(rec, op)
    notes = [unplaced_note(unplaced)] if unplaced else []
    if tl.command_log_ns.min() < tl.sample_log_ns[op].min():
        notes.append("the first force command precedes every point-C sample: the first "
                     f"sample is taken as the rest position (under {rest:g} N)")
    if rec.refused:
        notes.append(f"{rec.refused} non-finite force command(s) ignored (the device keeps "
                     "the last)")
    if nonfinite:
        notes.append(f"{nonfinite} point-C sample(s) of {pt} with a non-finite "
                     f"{rec.out_name} left out (gaps on the grid)")
    return OnGrid(grid, grid.t, y - origin, u, rest, origin, n_origin, slots, clock, notes,
                  starts, len(placed), unplaced, stamps, leads)


def unplaced_note(n: int) -> str:
    return (f"{n} reset(s) of the device whose diagnostics do not say after which sample: "
            "the identification and the re-simulation do not follow them")


def _rest_starts(rec: Recorded, grid: Grid, op, oc, u, held_idx) -> tuple:
    """([(the slot the device starts again from rest at, the first command after the
    reset in the file)] of the resets placed, how many are not placed): after each reset
    its diagnostics tell, the slot after that of the newest sample before it (its stamp is
    in the report; the slot is the stamp's, whether that sample and the next were recorded
    or lost). A reset leaves the device under no force: from that slot on, a slot that
    would hold a command from before the reset (earlier in the file than its report) holds
    0 in ``u`` (in place); one after it holds, even a stamped answer to a sample before the
    reset (the device applies a stale command). Before and after are the file's order, the
    recorder's arrival order (log times can be equal)."""
    stamps = rec.timeline.sample_stamp_ns[op]
    placed, unknown = [], 0
    for stamp, commands_before, samples_before in rec.resets:
        logged = op < samples_before            # the samples recorded before the report
        if not logged.any():
            continue           # before the first sample: the record starts from rest
        s = _start_slot(grid, stamps, logged, stamp)
        if s is None:
            unknown += 1
            continue
        if s >= grid.n:
            continue           # after the last sample: nothing to cut
        placed.append((s, commands_before))
        before = oc < commands_before
        k = held_idx[s:]
        u[s:][(k >= 0) & before[np.clip(k, 0, None)]] = 0.0
    return placed, unknown


def _leads(rec: Recorded, grid: Grid, op, placed) -> dict:
    """Per start slot, [(how long before its sample [s], force [N])] of the commands the
    device took from their arrival after the reset and before that sample: those after the
    report and before the sample in the file (the sample lost: dated before its instant);
    starts without one are left out."""
    out = {}
    tl = rec.timeline
    if rec.command_after is None:
        return out
    first_ns = tl.sample_ns[op[0]]              # (the grid's instants are from it)
    for s, i in placed:                         # i: the first command after the report
        out.pop(s, None)                        # (the latest of two resets decides)
        t_s = (first_ns + grid.t0_ns + grid.step_ns * s) * 1e-9
        at = np.flatnonzero(grid.slot == s)     # the sample of slot s (none if lost)
        held = []
        for k in range(i, rec.force.size):
            t = tl.command_t[k]
            if (rec.command_after[k] > op[at[0]]) if at.size else not t < t_s:
                break                           # (after that sample)
            held.append((float(t_s - t) if math.isfinite(t) and t < t_s else 0.0,
                         float(rec.force[k])))
        if held:
            out[s] = held
    return out


def _start_slot(grid: Grid, stamps, logged, stamp) -> int | None:
    """The slot after the one of ``stamp`` (the newest sample before a reset), from the
    newest sample recorded before the report and stamped at or before it; None when the
    report does not place it (no stamp, or one the samples around the report contradict:
    more than REPORT_LAG recorded before it stamped after the reset, or after it stamped
    before; fewer are a queue's reordering)."""
    prev = np.flatnonzero(logged & (stamps <= stamp)) if stamp is not None else ()
    if not len(prev) or np.count_nonzero(logged & (stamps > stamp)) > REPORT_LAG \
            or np.count_nonzero(~logged & (stamps <= stamp)) > REPORT_LAG:
        return None
    i = prev[np.argmax(stamps[prev])]
    return int(grid.slot[i]) + int(round((stamp - stamps[i]) / grid.step_ns)) + 1


def _held_force(rec: Recorded, grid: Grid, op, oc, slots, rest) -> tuple:
    """(force held over each slot, the clock that placed it, per slot the index of the
    command held (in log order; -1: none))."""
    tl = rec.timeline
    if not tl.stamps:
        clock = "log times (both topics)"
    elif np.median(np.abs(tl.sample_log_ns - tl.sample_stamp_ns)) < 1e9:
        clock = "header stamps (point C), log times (force commands)"
    else:       # another clock (simulated time)
        clock = ("header stamps (point C, another clock than the recorder's; force "
                 "commands placed by their log times among point C's)")
    sc = rec.command_stamp_ns
    if (sc is not None and tl.stamps
            and np.mean(np.isin(sc, tl.sample_stamp_ns[op])) > 0.9):
        # stamped commands (joint_command) name the sample they answer
        idx = stamped_slots(grid, tl.sample_stamp_ns[op], sc[oc])
        clock = "header stamps (point C and the stamped force commands)"
    else:
        idx = held_index(slots[oc], grid.n)
    fc = rec.force[oc]
    return np.where(idx >= 0, fc[np.clip(idx, 0, None)], rest), clock, idx


def _origin(rec: Recorded, op) -> tuple[float, int]:
    """(point C's rest position, the samples it is the mean of): the samples logged before
    the first command (the first sample if there are none)."""
    tl = rec.timeline
    logs, y = tl.sample_log_ns[op], rec.y[op]
    before = logs < tl.command_log_ns.min()
    if np.any(before):
        return float(np.mean(y[before])), int(np.count_nonzero(before))
    return float(y[0]), 1
