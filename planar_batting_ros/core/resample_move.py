r"""The filter's move step: a resampled member's jittered angle and spin kept only where the
recent frames agree (resample-move, Gilks and Berzuini; DESIGN §5).

Roughening jitters each member's angle and spin after every resampling, and a sharp frame
resamples up to four times. Flight is deterministic, so that jitter is process noise the
object does not have: a wrong outline can follow the silhouettes frame by frame along an angle
track no flight has, while the frames behind it, which no longer weigh anything, would have
ruled that track out. Seed 14's re-serve (a superellipse), for one: the filter split it 50/50
with an ellipse in flight, where the Bayes posterior named the superellipse at 1.0.

The move is a few Metropolis-Hastings steps on each member's (angle, spin), its centre of mass
and velocity held where roughening put them. The target is the member's likelihood of the
window's frames, each frame's readings weighed on the member flown back ballistically to that
frame's stamp:

    accept (phi', omega') with probability min(1, L(phi', omega') / L(phi, omega)),

    log L = sum over frames f, cameras c of  e_f log p(z_fc | pose at t_f),

with ``e_f = 1`` for the frames before this one and, for this frame, the exponent of its
likelihood applied so far (a tempered update has applied only part of it). Only readings with
both endpoints on the screen are weighed (the compiled likelihood's case). Frames before a
member's last impact are left out, since the flight back is ballistic. The first step's
proposal is the jitter itself (a Gaussian about the member's drawn angle and spin, symmetric).
Each further step adds to the member's state the jitter that roughening gave a member of its
shape drawn at random, with a random sign: a proposal independent of the state and symmetric,
of the kernel's own scale. One step (the default) leaves the members of a small set where
their single jitter fell. At N = 200, 28 members per shape sample its angle and spin, and the
true shape's lost to a wrong one's that happened to fit: below 0.01 on the true shape 3 s
after 17 of 40 serves (seeds 0-19). Three steps brought that to 7, but the planner batted
worse on them (doc/estimation.md, "More steps of the move").

The last step, with the filter's ``spin_walk`` above 0 (0.3 rad/s measured; off by default),
walks the spin: each member's spin plus a Gaussian of that scale, its angle held at the
window's middle, weighed by the window and by its older frames, those that left it, one every
:data:`OLDER_FRAME_GAP` and 2 s back at most. A shape collapsed onto one member has no spread
of its own left (the jitter's floor is 0.01 rad/s), nor have the donors of the further steps:
its spin stays where its first survivor had it. At N = 200 seed 1's first serve, an ellipse
with spin -0.11 rad/s, was held at -0.9 rad/s from 0.3 s; its outline drifted off the
silhouettes at 0.8 rad/s until the egg took over at 1.1 s, in flight. With the walk, 75 % of
serves (seeds 0-19) had 0.9 on the true shape 3 s after the serve, against 47.5 %. The older
frames hold it: ten frames 0.18 s apart pin a spin to some 0.3 rad/s, a walk that they alone
weighed spread the members' spins to 0.6 rad/s, and Table I fell by a third; with the older
frames the spins' spread is 0.3 rad/s and Table I was kept on the default world, but on the
paper's world, whose one camera sees no spin, it fell (doc/estimation.md, "The spin's walk").

Cost: a member-frame is one image per camera for each of the two angles of the first step;
each further step images only its proposal, the walk its proposal in as many older frames.
The window is the last :data:`WINDOW_FRAMES` frames, shortened to what the filter's
``move_budget`` allows for the members it moves (every member of a shape with
:data:`MOVED_SHAPE_SHARE` of the posterior or more: the others' outlines no longer explain the
readings, and moving them changes nothing the belief shows), and the steps are as many of the
filter's ``move_steps`` as the budget then allows; the walk, when the budget has room for it
after them (at N = 200, not at N = 2,000: there it doubled the p95 latency in the graph). The
search (:func:`search_turns`) costs the same at any set size; it takes the members the budget
leaves after a move of the whole set (:func:`searched_per_shape`: 4 of each shape at N = 200,
none from N = 1,000).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from planar_batting_ros.core.camera import (
    CameraReading,
    _camera_pose,
    _log_on_screen,
    _on_screen,
    image_of,
    outlier_log_density,
)
from planar_batting_ros.core.config import CameraConfig
from planar_batting_ros.core.flight import ballistic
from planar_batting_ros.core.parallel_rows import ROWS_IN_PARALLEL

WINDOW_FRAMES = 10
# The search's grids: cells of a shape's period of angle, and of spin in [-search_spin,
# search_spin].
SEARCH_ANGLE_CELLS = 36
SEARCH_SPIN_CELLS = 24
# Frames of the window, spread over it, that the search's spin proposal weighs (a proposal
# need not weigh all the target does; the frames' span is what tells the spin).
SEARCH_SPIN_FRAMES = 4
# [s] between the older frames the spin's walk weighs: WINDOW_FRAMES of them reach 2 s back.
OLDER_FRAME_GAP = 0.2
MOVED_SHAPE_SHARE = 0.01
# Members from which the window's likelihood runs on all cores (see parallel_rows).
PARALLEL_MEMBERS = 256


class FrameWindow:
    """The last frames' on-screen readings, as the move's kernel takes them. With
    ``older_gap`` [s], the frames that leave it are kept too, one every ``older_gap`` at most,
    the last ``capacity`` of them, as the window :attr:`older` (None without)."""

    def __init__(self, cameras: tuple[CameraConfig, ...], capacity: int = WINDOW_FRAMES,
                 older_gap: float | None = None):
        self.cameras = cameras
        self.capacity = capacity
        c = len(cameras)
        self.poses = np.array([_camera_pose(camera) for camera in cameras], dtype=float)
        self.sigma = np.array([camera.noise_stddev for camera in cameras], dtype=float)
        self.stamps = np.zeros(0)
        self.readings = np.zeros((0, c, 3))  # (a, b, outlier density q) per frame and camera
        self.used = np.zeros((0, c), dtype=np.bool_)
        self.older_gap = older_gap
        self.older = None if older_gap is None else FrameWindow(cameras, capacity)

    def __len__(self) -> int:
        return len(self.stamps)

    def clear(self) -> None:
        self.stamps, self.readings, self.used = (a[:0] for a in (self.stamps, self.readings,
                                                                 self.used))
        if self.older is not None:
            self.older.clear()

    def add(self, stamp: float, readings: list[CameraReading | None]) -> None:
        """Append a frame (one reading or None per camera), dropping the oldest past the
        window's capacity."""
        row = np.zeros((1, len(self.cameras), 3))
        used = np.zeros((1, len(self.cameras)), dtype=np.bool_)
        for k, (camera, reading) in enumerate(zip(self.cameras, readings)):
            if reading is not None and _on_screen(reading, camera):
                a, b = float(reading.u_min), float(reading.u_max)
                row[0, k] = a, b, math.exp(outlier_log_density(True, a, b, camera))
                used[0, k] = True
        self._append(stamp, row, used)

    def spread(self, count: int) -> FrameWindow:
        """A window of ``count`` of these frames, spread from the first to the last."""
        thinned = FrameWindow(self.cameras, self.capacity)
        chosen = np.unique(np.linspace(0, len(self) - 1, count).round().astype(np.intp))
        thinned.stamps = self.stamps[chosen]
        thinned.readings, thinned.used = self.readings[chosen], self.used[chosen]
        return thinned

    def _append(self, stamp: float, row: np.ndarray, used: np.ndarray) -> None:
        older = self.older
        if older is not None and len(self) == self.capacity and (
                not len(older) or self.stamps[0] - older.stamps[-1] >= self.older_gap - 1e-9):
            older._append(self.stamps[0], self.readings[:1], self.used[:1])
        keep = slice(-self.capacity, None)
        self.stamps = np.append(self.stamps, stamp)[keep]
        self.readings = np.concatenate([self.readings, row])[keep]
        self.used = np.concatenate([self.used, used])[keep]


def window_log_likelihood(window: FrameWindow, shapes, iterations, floor: float, now: float,
                          exponent_now: float, gravity, frames: int, rows, position, velocity,
                          turn, shape, flying_since) -> np.ndarray:
    """(M,) ``log L`` over the last ``frames`` frames of the window for the members ``rows``
    at the centres of mass ``position``, ``velocity`` and the (angle, spin) arrays ``turn``,
    all over the whole set; ``flying_since`` (N,) each member's last impact [s]; ``now`` the
    stamp of the set, which is the window's last frame, weighed with ``exponent_now``."""
    first = max(0, len(window) - frames)
    exponent = np.ones(len(window) - first)
    if len(exponent) and window.stamps[-1] == now:
        exponent[-1] = exponent_now
    return _window_log_likelihood(
        *shapes.tables, shapes.radius, window.poses, np.asarray(iterations, dtype=np.intp),
        window.sigma, float(floor), window.stamps[first:] - now, window.readings[first:],
        window.used[first:], exponent, float(gravity[0]), float(gravity[1]),
        np.ascontiguousarray(rows, dtype=np.intp), position, velocity, turn[0], turn[1],
        shape.astype(np.intp), flying_since - now)


@njit(cache=True, parallel=ROWS_IN_PARALLEL)
def _window_log_likelihood(h_flat, dh_flat, step, radius, poses, iterations, sigma, floor,
                           offsets, readings, used, exponent, gx, gy, rows, position, velocity,
                           angle, spin, shape, flying_since):
    total = np.empty(len(rows))
    if len(rows) < PARALLEL_MEMBERS:
        for j in range(len(rows)):
            total[j] = _member_log_likelihood(h_flat, dh_flat, step, radius, poses, iterations,
                                              sigma, floor, offsets, readings, used, exponent,
                                              gx, gy, rows[j], position, velocity, angle, spin,
                                              shape, flying_since)
    else:
        for j in prange(len(rows)):
            total[j] = _member_log_likelihood(h_flat, dh_flat, step, radius, poses, iterations,
                                              sigma, floor, offsets, readings, used, exponent,
                                              gx, gy, rows[j], position, velocity, angle, spin,
                                              shape, flying_since)
    return total


@njit(cache=True, inline="always")
def _member_log_likelihood(h_flat, dh_flat, step, radius, poses, iterations, sigma, floor,
                           offsets, readings, used, exponent, gx, gy, i, position, velocity,
                           angle, spin, shape, flying_since):
    total = 0.0
    k = shape[i]
    for f in range(len(offsets)):
        tau = offsets[f]
        if tau < flying_since[i]:
            continue  # before the member's last impact: the flight back is not ballistic
        x, y = ballistic(position[i, 0], position[i, 1], velocity[i, 0], velocity[i, 1], gx,
                         gy, tau)
        for c in range(len(sigma)):
            if not used[f, c]:
                continue
            cx, cy, ax, ay, axis, focal = poses[c]
            a, b, q = readings[f, c]
            lo, hi, front = image_of(h_flat, dh_flat, step, radius, cx, cy, ax, ay, axis,
                                     focal, x, y, angle[i] + spin[i] * tau, k, iterations[c])
            total += exponent[f] * _log_on_screen(lo, hi, front, a, b, sigma[c], floor, q)
    return total


def moved_frames(budget: int, members: int) -> int:
    """Frames of the window a move of ``members`` members may weigh within ``budget``
    member-frames (at most :data:`WINDOW_FRAMES`)."""
    return min(WINDOW_FRAMES, budget // max(members, 1))


def moved_steps(budget: int, members: int, frames: int, steps: int) -> int:
    """Metropolis-Hastings steps (at most ``steps``, at least one) of a move of ``members``
    members over ``frames`` frames within ``budget`` member-frames, a step costing at most
    ``members * frames``."""
    return max(1, min(steps, budget // max(members * frames, 1)))


def walk_fits(budget: int, members: int, frames: int, older_frames: int, steps: int) -> bool:
    """Whether the spin's walk of ``members`` members still fits in ``budget`` member-frames
    after ``steps`` steps over ``frames`` frames: it weighs its proposal in the window and in
    ``older_frames`` older frames, and the members' present state in those older frames."""
    return members * (steps * frames + frames + 2 * older_frames) <= budget


def searched_per_shape(budget: int, set_size: int, shape_count: int, most: int) -> int:
    """Members of each shape (at most ``most``) the search may take within ``budget``
    member-frames, after a move of the whole set of ``set_size`` over the window: a member
    costs its angle's grid on one frame, its spin's grid at the proposed and at its own angle
    on :data:`SEARCH_SPIN_FRAMES` frames, and its target at both on the window and as many
    older frames. The search's cost does not grow with the set, the move's does: a small set,
    which needs the search, has room for it."""
    member = (SEARCH_ANGLE_CELLS + 2 * SEARCH_SPIN_CELLS * SEARCH_SPIN_FRAMES
              + 2 * 2 * WINDOW_FRAMES)
    room = budget - set_size * WINDOW_FRAMES
    return max(0, min(most, room // (member * shape_count)))


def search_turns(log_likelihood, members, angle, spin, period, spin_range, rng):
    """One independence Metropolis-Hastings step of the (angle, spin) of each of ``members``
    (M,) (rows of the set), their centres of mass held: the search of the move step.

    The proposal is drawn from the readings. The angle comes from the newest frame on a grid of
    :data:`SEARCH_ANGLE_CELLS` cells over the member's ``period`` (M,) [rad] (0: the angle is
    kept, as for the disk, which no camera turns). The spin then comes from
    :data:`SEARCH_SPIN_FRAMES` frames of the window on a grid of :data:`SEARCH_SPIN_CELLS`
    cells over ``[-spin_range, spin_range]``. Each is uniform in its cell, so the proposal's
    density is known wherever it can go, and the acceptance holds the target (the window's
    and the older frames' likelihood) invariant. The proposal does not depend on the member's
    own angle and spin. A member lost far from the truth can thus leave at once for the angle
    the newest frame shows, while the move's jitter only walks. The spin's draw is near
    uniform: over the window's 0.18 s its peak is narrower than a cell of 0.5 rad/s, and the
    grid's centres meet only the plateau where every frame but the newest is at the
    likelihood's floor. The frames after the search sort the spins out.

    ``log_likelihood(members, angle, spin, frames)`` is the members' log-likelihood at those
    (M,) angles and spins of the newest frame (``frames`` "newest"), of
    :data:`SEARCH_SPIN_FRAMES` frames spread over the window ("spread"), or of the target
    ("target"). Returns the members' angles and spins after the step.
    """
    m = len(members)
    angle, spin = np.asarray(angle, dtype=float), np.asarray(spin, dtype=float)
    new_angle, log_q_new, log_q_old = angle.copy(), np.zeros(m), np.zeros(m)
    turning = np.flatnonzero(period > 0)
    if len(turning):
        width = period[turning] / SEARCH_ANGLE_CELLS
        grid = (np.arange(SEARCH_ANGLE_CELLS) + 0.5)[None, :] * width[:, None]
        newest = log_likelihood(np.repeat(members[turning], SEARCH_ANGLE_CELLS),
                                grid.ravel(), np.repeat(spin[turning], SEARCH_ANGLE_CELLS),
                                "newest")
        cells, log_p = _draw_cells(newest.reshape(len(turning), -1), rng)
        offset = np.mod(angle[turning], period[turning])
        # The member's whole turns are kept: the outline repeats with the period, the angle's
        # record of the turns it made does not matter, and a wrap would be a jump of period.
        new_angle[turning] = angle[turning] - offset + (cells + rng.random(len(turning))) * width
        old_cells = np.minimum((offset / width).astype(np.intp), SEARCH_ANGLE_CELLS - 1)
        rows = np.arange(len(turning))
        log_q_new[turning] = log_p[rows, cells] - np.log(width)
        log_q_old[turning] = log_p[rows, old_cells] - np.log(width)
    edges = np.linspace(-spin_range, spin_range, SEARCH_SPIN_CELLS + 1)
    spin_width = edges[1] - edges[0]
    centres = edges[:-1] + 0.5 * spin_width
    # The spins' grids at the proposed angles and at the members' own, in one pass.
    both = log_likelihood(np.tile(np.repeat(members, SEARCH_SPIN_CELLS), 2),
                          np.repeat(np.concatenate([new_angle, angle]), SEARCH_SPIN_CELLS),
                          np.tile(centres, 2 * m), "spread").reshape(2 * m, -1)
    cells, log_p = _draw_cells(both, rng)
    new_spin = edges[cells[:m]] + rng.random(m) * spin_width
    old_cells = np.clip(np.floor((spin - edges[0]) / spin_width).astype(np.intp), 0,
                        SEARCH_SPIN_CELLS - 1)
    rows = np.arange(m)
    log_q_new += log_p[rows, cells[:m]] - math.log(spin_width)
    # A spin outside the grid cannot be proposed, so no step may leave it for the grid.
    log_q_old = np.where(np.abs(spin) < spin_range,
                         log_q_old + log_p[m + rows, old_cells] - math.log(spin_width), -np.inf)
    target = log_likelihood(np.tile(members, 2), np.concatenate([new_angle, angle]),
                            np.concatenate([new_spin, spin]), "target")
    accept = np.log(rng.random(m)) < target[:m] - target[m:] + log_q_old - log_q_new
    return np.where(accept, new_angle, angle), np.where(accept, new_spin, spin)


def _draw_cells(log_weights: np.ndarray, rng) -> tuple[np.ndarray, np.ndarray]:
    """One cell of each row of ``log_weights`` (R, K), drawn with probability proportional to
    ``exp``; returns the cells (R,) and the rows' normalised log-probabilities (R, K)."""
    log_p = log_weights - log_weights.max(axis=1, keepdims=True)
    log_p -= np.log(np.exp(log_p).sum(axis=1, keepdims=True))
    cumulative = np.cumsum(np.exp(log_p), axis=1)
    cells = (cumulative < rng.random(len(log_p))[:, None] * cumulative[:, -1:]).sum(axis=1)
    return np.minimum(cells, log_p.shape[1] - 1), log_p
