"""The damped-least-squares descent of `scene.ik`, compiled (numba) for a serial chain.

A descent step in Python spends most of its time in call overhead: about 25 small calls into
Pinocchio and numpy for a 6x7 problem. This module does the same step (forward kinematics of the
chain, the frame's local Jacobian, Pinocchio's log6 and Jlog6, a damped least-squares solve, the
step bound and the joint limits) in one compiled loop. `scene.ik` checks every converged answer
with Pinocchio's own kinematics, so this kernel decides where a descent goes, never what counts as
a grasp.

The chain is what `ChainModel.from_pinocchio` reads from a Pinocchio model: the joints from the
root to the frame's joint, each revolute or prismatic about one axis of its frame (every robot of
`scene.robots`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
from numba import njit

REVOLUTE, PRISMATIC = 0, 1
_AXES = {"X": 0, "Y": 1, "Z": 2}
# Below this rotation angle the series expansions of log3/log6/Jlog6 are used (Pinocchio's
# TaylorSeriesExpansion<double>::precision<3>()).
_SMALL_ANGLE = float(np.finfo(float).eps) ** (1.0 / 3.0)


class UnsupportedChainError(ValueError):
    """A joint on the chain that is not a one-axis revolute or prismatic joint."""


def chain_joints(model: pin.Model, frame_id: int) -> list[int]:
    """Joint ids from the root to the frame's joint, in that order (empty: fixed to the root)."""
    joints = []
    joint = model.frames[frame_id].parentJoint
    while joint > 0:
        joints.append(joint)
        joint = model.parents[joint]
    return joints[::-1]


@dataclass(frozen=True)
class ChainModel:
    """The kinematic chain from the world to one frame, as flat arrays for the compiled kernel."""

    parent_rotations: np.ndarray     # (n, 3, 3): each joint's placement in its parent joint
    parent_translations: np.ndarray  # (n, 3)
    axes: np.ndarray                 # (n,) 0, 1, 2: the joint's axis in its own frame
    kinds: np.ndarray                # (n,) REVOLUTE or PRISMATIC
    q_indices: np.ndarray            # (n,) the joint's entry in q
    frame_rotation: np.ndarray       # the frame in the last joint's frame
    frame_translation: np.ndarray

    def columns(self, nq: int, active: np.ndarray) -> np.ndarray:
        """column_of[i]: q[i]'s column among `active`, -1 for the others."""
        column_of = np.full(nq, -1, dtype=np.int64)
        column_of[active] = np.arange(len(active))
        return column_of

    @classmethod
    def from_pinocchio(cls, model: pin.Model, frame_id: int) -> ChainModel:
        joints = chain_joints(model, frame_id)
        axes, kinds = [], []
        for j in joints:
            name = model.joints[j].shortname()
            # JointModelRZ, JointModelPX, ... (unaligned and multi-dof joints are refused)
            kind = {"JointModelR": REVOLUTE, "JointModelP": PRISMATIC}.get(name[:-1])
            if kind is None or name[-1] not in _AXES or model.joints[j].nq != 1:
                raise UnsupportedChainError(f"joint {model.names[j]!r} ({name}) is not a one-axis "
                                            "revolute or prismatic joint")
            axes.append(_AXES[name[-1]])
            kinds.append(kind)
        placement = model.frames[frame_id].placement
        return cls(
            parent_rotations=np.array([model.jointPlacements[j].rotation for j in joints]),
            parent_translations=np.array([model.jointPlacements[j].translation for j in joints]),
            axes=np.array(axes, dtype=np.int64), kinds=np.array(kinds, dtype=np.int64),
            q_indices=np.array([model.idx_qs[j] for j in joints], dtype=np.int64),
            frame_rotation=placement.rotation.copy(), frame_translation=placement.translation.copy())


@njit(cache=True)
def _log3_into(r, w):
    """Fills w with the rotation vector of `r`, returns its angle (as Pinocchio's log3; robust
    near pi)."""
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    cosine = min(1.0, max(-1.0, 0.5 * (trace - 1.0)))
    theta = math.acos(cosine)
    w[0] = r[2, 1] - r[1, 2]
    w[1] = r[0, 2] - r[2, 0]
    w[2] = r[1, 0] - r[0, 1]
    if theta < 1e-4:
        scale = 0.5 * (1.0 + theta * theta / 6.0)
        for i in range(3):
            w[i] *= scale
    elif theta < math.pi - 1e-2:
        scale = 0.5 * theta / math.sin(theta)
        for i in range(3):
            w[i] *= scale
    else:
        # Near pi the antisymmetric part vanishes: the axis comes from the symmetric part
        # (R + R^T)/2 = cos I + (1 - cos) a a^T, read on its largest diagonal entry; the sign from
        # the antisymmetric part there (either sign at exactly pi).
        k = 0
        for i in range(1, 3):
            if r[i, i] > r[k, k]:
                k = i
        one_minus_cos = 1.0 - cosine
        a_k = math.sqrt(max(0.0, (r[k, k] - cosine) / one_minus_cos))
        sign = -1.0 if w[k] < 0.0 else 1.0
        axis = np.empty(3)
        for i in range(3):
            axis[i] = a_k if i == k else (r[i, k] + r[k, i]) / (2.0 * one_minus_cos * a_k)
        norm = math.sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2])
        for i in range(3):
            w[i] = sign * theta * axis[i] / norm
    return theta


@njit(cache=True)
def _log6_jlog6_into(r, p, error, jlog, a, c):
    """Fills error with Pinocchio's log6 (linear, angular) of (r, p) and jlog with its Jlog6;
    a and c are 3x3 work arrays."""
    w = error[3:]
    theta = _log3_into(r, w)
    t2 = theta * theta
    if theta < _SMALL_ANGLE:
        alpha = 1.0 - t2 / 12.0 - t2 * t2 / 720.0
        beta = 1.0 / 12.0 + t2 / 720.0
        beta_dot_over_theta = 1.0 / 360.0
        alpha3 = 1.0 / 12.0 + t2 / 720.0           # Jlog3's terms
        diagonal3 = 0.5 * (2.0 - t2 / 6.0)
    else:
        st, ct = math.sin(theta), math.cos(theta)
        alpha = theta * st / (2.0 * (1.0 - ct))
        beta = 1.0 / t2 - st / (2.0 * theta * (1.0 - ct))
        inv_2_2ct = 1.0 / (2.0 * (1.0 - ct))
        beta_dot_over_theta = -2.0 / (t2 * t2) + (1.0 + st / theta) * inv_2_2ct / t2
        st_1mct = st / (1.0 - ct)
        alpha3 = 1.0 / t2 - st_1mct / (2.0 * theta)
        diagonal3 = 0.5 * theta * st_1mct
    w_dot_p = w[0] * p[0] + w[1] * p[1] + w[2] * p[2]
    cross = (w[1] * p[2] - w[2] * p[1], w[2] * p[0] - w[0] * p[2], w[0] * p[1] - w[1] * p[0])
    for i in range(3):
        error[i] = alpha * p[i] - 0.5 * cross[i] + beta * w_dot_p * w[i]
    # a = Jlog3 = alpha3 w w^T + diagonal3 I + [w]x / 2
    # c = (bdot w.p w - (t2 bdot + 2 beta) p) w^T + beta w p^T + beta w.p I + [p]x / 2
    k = t2 * beta_dot_over_theta + 2.0 * beta
    for i in range(3):
        u = beta_dot_over_theta * w_dot_p * w[i] - k * p[i]
        for j in range(3):
            a[i, j] = alpha3 * w[i] * w[j]
            c[i, j] = u * w[j] + beta * w[i] * p[j]
        a[i, i] += diagonal3
        c[i, i] += beta * w_dot_p
    for m, v in ((a, w), (c, p)):
        m[0, 1] -= 0.5 * v[2]
        m[0, 2] += 0.5 * v[1]
        m[1, 0] += 0.5 * v[2]
        m[1, 2] -= 0.5 * v[0]
        m[2, 0] -= 0.5 * v[1]
        m[2, 1] += 0.5 * v[0]
    # Jlog6 = [[a, c a], [0, a]]
    for i in range(3):
        for j in range(3):
            jlog[i, j] = a[i, j]
            jlog[i, 3 + j] = c[i, 0] * a[0, j] + c[i, 1] * a[1, j] + c[i, 2] * a[2, j]
            jlog[3 + i, j] = 0.0
            jlog[3 + i, 3 + j] = a[i, j]


def log6_and_jlog6(rotation: np.ndarray, translation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio's log6 (as a 6-vector, linear first) and Jlog6 of an SE(3) element."""
    error, jlog = np.empty(6), np.empty((6, 6))
    _log6_jlog6_into(np.ascontiguousarray(rotation), np.ascontiguousarray(translation), error, jlog,
                     np.empty((3, 3)), np.empty((3, 3)))
    return error, jlog


@njit(cache=True)
def _chain_pose_and_jacobian(q, parent_rotations, parent_translations, axes, kinds, q_indices,
                             frame_rotation, frame_translation, column_of,
                             frame_r, frame_p, jac, origins, world_axes):
    """Fills frame_r, frame_p (the frame's world pose) and jac (its LOCAL Jacobian; column
    column_of[i] is q[i]'s, none where column_of[i] < 0); origins and world_axes are work arrays
    of shape (n, 3)."""
    n = axes.shape[0]
    rot = np.eye(3)
    pos = np.zeros(3)
    tmp = np.empty((3, 3))
    for k in range(n):
        pr, pt = parent_rotations[k], parent_translations[k]
        for i in range(3):
            pos[i] += rot[i, 0] * pt[0] + rot[i, 1] * pt[1] + rot[i, 2] * pt[2]
        for i in range(3):
            for j in range(3):
                tmp[i, j] = rot[i, 0] * pr[0, j] + rot[i, 1] * pr[1, j] + rot[i, 2] * pr[2, j]
        axis = axes[k]
        value = q[q_indices[k]]
        if kinds[k] == REVOLUTE:
            # rot = tmp @ R_axis(value): only the two columns other than the axis change.
            c, s = math.cos(value), math.sin(value)
            a, b = (axis + 1) % 3, (axis + 2) % 3
            for i in range(3):
                rot[i, axis] = tmp[i, axis]
                rot[i, a] = c * tmp[i, a] + s * tmp[i, b]
                rot[i, b] = -s * tmp[i, a] + c * tmp[i, b]
        else:
            for i in range(3):
                for j in range(3):
                    rot[i, j] = tmp[i, j]
            for i in range(3):
                pos[i] += value * rot[i, axis]
        for i in range(3):
            origins[k, i] = pos[i]
            world_axes[k, i] = rot[i, axis]
    for i in range(3):
        frame_p[i] = pos[i] + rot[i, 0] * frame_translation[0] + rot[i, 1] * frame_translation[1] \
            + rot[i, 2] * frame_translation[2]
        for j in range(3):
            frame_r[i, j] = rot[i, 0] * frame_rotation[0, j] + rot[i, 1] * frame_rotation[1, j] \
                + rot[i, 2] * frame_rotation[2, j]
    jac[:, :] = 0.0
    for k in range(n):
        column = column_of[q_indices[k]]
        if column < 0:
            continue
        z0, z1, z2 = world_axes[k, 0], world_axes[k, 1], world_axes[k, 2]
        if kinds[k] == REVOLUTE:
            d0, d1, d2 = frame_p[0] - origins[k, 0], frame_p[1] - origins[k, 1], frame_p[2] - origins[k, 2]
            v0, v1, v2 = z1 * d2 - z2 * d1, z2 * d0 - z0 * d2, z0 * d1 - z1 * d0
            for i in range(3):   # expressed in the frame: frame_r^T
                jac[i, column] = frame_r[0, i] * v0 + frame_r[1, i] * v1 + frame_r[2, i] * v2
                jac[3 + i, column] = frame_r[0, i] * z0 + frame_r[1, i] * z1 + frame_r[2, i] * z2
        else:
            for i in range(3):
                jac[i, column] = frame_r[0, i] * z0 + frame_r[1, i] * z1 + frame_r[2, i] * z2


def frame_pose_and_jacobian(chain: ChainModel, q: np.ndarray, active: np.ndarray):
    """The frame's world pose (rotation, translation) and its LOCAL Jacobian over q[active]."""
    n = len(chain.axes)
    frame_r, frame_p = np.empty((3, 3)), np.empty(3)
    jac = np.empty((6, len(active)))
    _chain_pose_and_jacobian(q, chain.parent_rotations, chain.parent_translations, chain.axes, chain.kinds,
                             chain.q_indices, chain.frame_rotation, chain.frame_translation,
                             chain.columns(len(q), active), frame_r, frame_p, jac,
                             np.empty((n, 3)), np.empty((n, 3)))
    return frame_r, frame_p, jac


@njit(cache=True)
def _solve_spd(a, b, n):
    """Solves a x = b in place of b for a symmetric positive-definite n x n `a` (Cholesky);
    False if `a` is not positive definite."""
    for j in range(n):
        d = a[j, j]
        for k in range(j):
            d -= a[j, k] * a[j, k]
        if d <= 0.0:
            return False
        d = math.sqrt(d)
        a[j, j] = d
        for i in range(j + 1, n):
            s = a[i, j]
            for k in range(j):
                s -= a[i, k] * a[j, k]
            a[i, j] = s / d
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= a[i, k] * b[k]
        b[i] = s / a[i, i]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for k in range(i + 1, n):
            s -= a[k, i] * b[k]
        b[i] = s / a[i, i]
    return True


@njit(cache=True)
def _descend(q, target_r, target_p, lower, upper, active, column_of,
             parent_rotations, parent_translations, axes, kinds, q_indices, frame_rotation, frame_translation,
             max_iterations, tol_t2, tol_r2, damping, max_step, stall_window, stall_ratio2):
    q = q.copy()
    n, m = axes.shape[0], active.shape[0]
    frame_r, frame_p = np.empty((3, 3)), np.empty(3)
    local_jac, jac = np.empty((6, m)), np.empty((6, m))
    origins, world_axes = np.empty((n, 3)), np.empty((n, 3))
    gram, jlog = np.empty((6, 6)), np.empty((6, 6))
    offset_r, offset_p, error = np.empty((3, 3)), np.empty(3), np.empty(6)
    work_a, work_c = np.empty((3, 3)), np.empty((3, 3))
    step = np.empty(m)
    squared_errors = np.empty(max_iterations + 1)
    for i in range(max_iterations + 1):
        _chain_pose_and_jacobian(q, parent_rotations, parent_translations, axes, kinds, q_indices,
                                 frame_rotation, frame_translation, column_of,
                                 frame_r, frame_p, local_jac, origins, world_axes)
        # offset = frame^-1 target: rotation frame_r^T target_r, translation frame_r^T (target_p - frame_p)
        for a in range(3):
            offset_p[a] = frame_r[0, a] * (target_p[0] - frame_p[0]) + frame_r[1, a] * (target_p[1] - frame_p[1]) \
                + frame_r[2, a] * (target_p[2] - frame_p[2])
            for b in range(3):
                offset_r[a, b] = frame_r[0, a] * target_r[0, b] + frame_r[1, a] * target_r[1, b] \
                    + frame_r[2, a] * target_r[2, b]
        _log6_jlog6_into(offset_r, offset_p, error, jlog, work_a, work_c)
        translation2 = error[0] * error[0] + error[1] * error[1] + error[2] * error[2]
        rotation2 = error[3] * error[3] + error[4] * error[4] + error[5] * error[5]
        if translation2 < tol_t2 and rotation2 < tol_r2:
            return q, True, min(i + 1, max_iterations)
        if i == max_iterations:
            break
        if stall_window > 0:
            squared_errors[i] = translation2 + rotation2
            if i >= stall_window and squared_errors[i] > stall_ratio2 * squared_errors[i - stall_window]:
                return q, False, i + 1
        # jac = Jlog6 @ local_jac (Jlog6's lower-left block is zero)
        for r in range(6):
            for c in range(m):
                s = 0.0
                for k in range(3 if r >= 3 else 0, 6):
                    s += jlog[r, k] * local_jac[k, c]
                jac[r, c] = s
        for r in range(6):
            for c in range(r + 1):
                s = 0.0
                for k in range(m):
                    s += jac[r, k] * jac[c, k]
                gram[r, c] = s
                gram[c, r] = s
            gram[r, r] += damping
        if not _solve_spd(gram, error, 6):
            return q, False, i + 1
        biggest = 0.0
        for c in range(m):
            s = 0.0
            for r in range(6):
                s += jac[r, c] * error[r]
            step[c] = s
            biggest = max(biggest, abs(s))
        scale = max_step / biggest if biggest > max_step else 1.0
        for c in range(m):
            j = active[c]
            q[j] = min(max(q[j] + step[c] * scale, lower[j]), upper[j])
    return q, False, max_iterations


def descend(chain: ChainModel, q: np.ndarray, target: pin.SE3, lower: np.ndarray, upper: np.ndarray,
            active: np.ndarray, p, column_of: np.ndarray | None = None,
            ) -> tuple[np.ndarray, bool, int]:
    """Damped least squares from q towards `target` (the frame's world pose), moving q[active]
    within [lower, upper]: (q, converged, steps taken). `p` holds the settings (`scene.ik.IkParams`).

    Each step: the error is log6(frame^-1 target) in the frame, J = Jlog6 x the frame's LOCAL
    Jacobian, step = J^T (J J^T + damping I)^-1 error, scaled down to max_step on its largest
    entry, then clamped to the limits. It stops converged when the error's translation and rotation
    are within the tolerances, and gives up after max_iterations, or once the squared error has
    not fallen below stall_ratio^2 x its value stall_window steps earlier (0: never).
    `column_of` is `chain.columns(len(q), active)`, for a caller that keeps it."""
    if column_of is None:
        column_of = chain.columns(len(q), active)
    # Contiguous arrays: one compiled signature (another layout would compile, and cache, another).
    contiguous = np.ascontiguousarray
    return _descend(contiguous(q, dtype=float), contiguous(target.rotation), contiguous(target.translation),
                    contiguous(lower, dtype=float), contiguous(upper, dtype=float),
                    contiguous(active, dtype=np.int64), column_of, chain.parent_rotations,
                    chain.parent_translations, chain.axes, chain.kinds, chain.q_indices, chain.frame_rotation,
                    chain.frame_translation, int(p.max_iterations), float(p.translation_tolerance) ** 2,
                    float(p.rotation_tolerance) ** 2, float(p.damping), float(p.max_step),
                    int(p.stall_window), float(p.stall_ratio) ** 2)


def _load_compiled() -> None:
    """One descent on a one-joint chain, so that the compiled code is loaded (or compiled, once per
    machine, and cached) when this module is imported, not inside the first planning call."""
    chain = ChainModel(parent_rotations=np.eye(3)[None], parent_translations=np.zeros((1, 3)),
                       axes=np.array([2]), kinds=np.array([REVOLUTE]), q_indices=np.array([0]),
                       frame_rotation=np.eye(3), frame_translation=np.array([1.0, 0.0, 0.0]))
    # Any values of the right types (the compiled signature depends on types only).
    settings = SimpleNamespace(max_iterations=20, translation_tolerance=1e-4, rotation_tolerance=1e-3,
                               damping=1e-3, max_step=0.5, stall_window=20, stall_ratio=0.9)
    target = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.5])), np.array([np.cos(0.5), np.sin(0.5), 0.0]))
    descend(chain, np.zeros(1), target, np.full(1, -3.0), np.full(1, 3.0), np.array([0]), settings)


_load_compiled()
