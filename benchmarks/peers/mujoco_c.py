"""Peer: MuJoCo's C engine with the three controllers compiled, on every host core.

The closed loop of `uavland_jax.arm.reference.rollout_c` (same measurements: `mj_fullM`, `mj_jac`;
same control law (21), (19), (7) and outer loops; same set-point switching and statuses), with the
controller written in numba and installed as MuJoCo's control callback (`mjcb_control`) as a raw C
function pointer. MuJoCo then calls it inside `mj_step` without the Python interpreter: the Python
bindings release the GIL for the whole of `mj_step(m, d, nstep)` and do not take it for a ctypes
callback (MuJoCo's Python documentation, "Callbacks"), so a thread pool with one `MjModel` /
`MjData` per thread steps configurations on all host cores.

Per configuration, everything the callback needs lives in `MjData.userdata` (`LAYOUT`): the
addresses of the MjData arrays it reads and writes, the gains, the plant, the scenario, the
integrator and episode states. The callback finds `userdata` by its offset in the mjData struct,
found at start-up by looking for the array's address in the struct (no C header needed).

The control law differs from `rollout_c` only by the order of floating-point operations (numba's
matrix products and LAPACK solves against numpy's); `tests/test_peers.py` checks trajectories
against `rollout_c` to 1e-9.
"""

from __future__ import annotations

import ctypes
import glob
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
from numba import cfunc, njit, types

from benchmarks.peers._ptr import address, f64_view, load_i64, void_ptr
from benchmarks.peers.design_numba import _mm, _solve  # the same loops and partial-pivoting elimination
from uavland_jax.arm import model as arm_model
from uavland_jax.arm.control import ArmGains, OuterGains
from uavland_jax.arm.scenario import coerce, moves
from uavland_jax.episode import COMPLETED, DIVERGED, MAX_ERROR, MAX_TILT_DEG, NONFINITE, RUNNING, TIMEOUT
from uavland_jax.plant import Plant

N = arm_model.N_ARM
NQ, NV, NU = 11, 10, 11
S_MAX = 16  # set-points a scenario may have here

# MjData.userdata layout (float64 slots; addresses stored as int64 bit patterns)
ADDR = ("qpos", "qvel", "qfrc_bias", "site_xpos", "site_xmat", "xipos", "xmat", "ctrl", "scratch")
A0 = 0                       # addresses, len(ADDR)
STOP, TICK, DT = 9, 10, 11   # failure flag, ticks done, control period [s]
K0 = 12                      # K (6, 18)
USE_CM = K0 + 108
P0 = USE_CM + 1              # plant: m, g, J_xx, J_yy, J_zz, k_phi, k_theta, k_psi, k_wx, k_wy, k_wz
ARM0 = P0 + 11               # arm: k_EE, k_wEE, lam, k_n, d_n, payload, q_home (7)
SC0 = ARM0 + 13              # scenario: S, tol, timeout, moves (S_MAX, 3)
ST0 = SC0 + 3 + 3 * S_MAX    # state: int_r (3), int_Phi (3), r_0 (3), r_0 set, k, status, t_seg, t_end
MAGIC = ST0 + 16             # set by `prepare`: the callback leaves any other MjData alone
SIZE = MAGIC + 1
MAGIC_VALUE = 20260.5
SCRATCH = NV * NV + 4 * 3 * NV  # M, jacp, jacr (EE), cp, cr (UAV CM)

_TILT_MAX = float(np.radians(MAX_TILT_DEG))


@njit(cache=True, nogil=True, error_model="numpy")
def _mv(A, x):
    n, k = A.shape
    y = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for r in range(k):
            acc += A[i, r] * x[r]
        y[i] = acc
    return y


@njit(cache=True, nogil=True, error_model="numpy")
def _t(A):
    n, k = A.shape
    T = np.empty((k, n))
    for i in range(n):
        for j in range(k):
            T[j, i] = A[i, j]
    return T


@njit(cache=True, nogil=True, error_model="numpy")
def tick(ud, ee_site, uav_body):
    """One control tick on the MjData whose userdata is `ud` (after MuJoCo's velocity stage).

    The arithmetic of `arm.control.control_law` and `episode.switch`, as `rollout_c` runs
    them; the callback has filled the scratch with M (mj_fullM) and the two Jacobians (mj_jac).
    """
    qpos = f64_view(ud[A0 + 0:A0 + 1].view(np.int64)[0], NQ)
    qvel = f64_view(ud[A0 + 1:A0 + 2].view(np.int64)[0], NV)
    bias_all = f64_view(ud[A0 + 2:A0 + 3].view(np.int64)[0], NV)
    site_xpos = f64_view(ud[A0 + 3:A0 + 4].view(np.int64)[0], 3 * (ee_site + 1))
    site_xmat = f64_view(ud[A0 + 4:A0 + 5].view(np.int64)[0], 9 * (ee_site + 1))
    xipos = f64_view(ud[A0 + 5:A0 + 6].view(np.int64)[0], 3 * (uav_body + 1))
    xmat = f64_view(ud[A0 + 6:A0 + 7].view(np.int64)[0], 9 * (uav_body + 1))
    ctrl_out = f64_view(ud[A0 + 7:A0 + 8].view(np.int64)[0], NU)
    sc = f64_view(ud[A0 + 8:A0 + 9].view(np.int64)[0], SCRATCH)
    Mfull = sc[:NV * NV].reshape((NV, NV))
    jp = sc[NV * NV:NV * NV + 3 * NV].reshape((3, NV))
    jr = sc[NV * NV + 3 * NV:NV * NV + 6 * NV].reshape((3, NV))
    cp = sc[NV * NV + 6 * NV:NV * NV + 9 * NV].reshape((3, NV))
    cr = sc[NV * NV + 9 * NV:NV * NV + 12 * NV].reshape((3, NV))

    dt = ud[DT]
    t = ud[TICK] * dt
    K = ud[K0:K0 + 108].reshape((6, 18))
    w = ud[USE_CM]
    m, g = ud[P0], ud[P0 + 1]
    J_b = ud[P0 + 2:P0 + 5]
    k_att = ud[P0 + 5:P0 + 8]
    k_w = ud[P0 + 8:P0 + 11]
    k_EE, k_wEE, lam, k_n, d_n, payload = (ud[ARM0], ud[ARM0 + 1], ud[ARM0 + 2], ud[ARM0 + 3], ud[ARM0 + 4],
                                           ud[ARM0 + 5])
    q_home = ud[ARM0 + 6:ARM0 + 13]
    S = int(ud[SC0])
    tol, timeout = ud[SC0 + 1], ud[SC0 + 2]
    mv = ud[SC0 + 3:SC0 + 3 + 3 * S_MAX].reshape((S_MAX, 3))
    int_r = ud[ST0:ST0 + 3]
    int_Phi = ud[ST0 + 3:ST0 + 6]
    r_0 = ud[ST0 + 6:ST0 + 9]

    # measurements (reference.sense_c)
    r_EE = site_xpos[3 * ee_site:3 * ee_site + 3].copy()
    R_EE = site_xmat[9 * ee_site:9 * ee_site + 9].reshape((3, 3)).copy()
    r_CM = xipos[3 * uav_body:3 * uav_body + 3].copy()
    R_UAV = xmat[9 * uav_body:9 * uav_body + 9].reshape((3, 3)).copy()
    v_EE = _mv(jp, qvel)
    w_EE = _mv(jr, qvel)
    v_CM = _mv(cp, qvel)
    w_b = _mv(_t(R_UAV), _mv(cr, qvel))
    J = np.empty((6, N))
    J[:3] = jp[:, :N]
    J[3:] = jr[:, :N]
    Jp_cm = cp[:, :N].copy()
    M7 = Mfull[:N, :N].copy()
    q = qpos[:N].copy()
    qdot = qvel[:N].copy()

    # episode (scenario.advance), on the tracked point
    r = w * r_CM + (1.0 - w) * r_EE
    if ud[ST0 + 9] == 0.0:
        r_0[:] = r
        ud[ST0 + 9] = 1.0
    finite = np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel))
    tilt = np.arccos(min(max(R_UAV[2, 2], -1.0), 1.0))
    k = int(ud[ST0 + 10])
    status = int(ud[ST0 + 11])
    t_seg = ud[ST0 + 12]
    err = np.sqrt(np.sum((r - (r_0 + mv[k])) ** 2))
    running = status == RUNNING
    reached = err < tol
    last = k == S - 1
    diverged = (tilt > _TILT_MAX) or (err > MAX_ERROR)
    timed_out = (t - t_seg) > timeout
    if not finite:
        new = NONFINITE
    elif diverged:
        new = DIVERGED
    elif reached and last:
        new = COMPLETED
    elif timed_out:
        new = TIMEOUT
    else:
        new = RUNNING
    if running:
        status = new
    if running and status == RUNNING and reached and not last:
        k += 1
        ud[ST0 + 12] = t
    if running and status != RUNNING:
        ud[ST0 + 13] = t
    ud[ST0 + 10] = k
    ud[ST0 + 11] = status
    r_d = r_0 + mv[k]

    # control law (control.control_law)
    r_dot = w * v_CM + (1.0 - w) * v_EE
    Phi = np.empty(3)
    Phi[0] = np.arctan2(R_UAV[2, 1], R_UAV[2, 2])
    Phi[1] = -np.arcsin(min(max(R_UAV[2, 0], -1.0), 1.0))
    Phi[2] = np.arctan2(R_UAV[1, 0], R_UAV[0, 0])
    xi = np.empty(18)
    xi[0:3] = r_dot
    xi[3:6] = r - r_0
    xi[6:9] = w_b
    xi[9:12] = Phi
    xi[12:15] = int_r
    xi[15:18] = int_Phi
    u = -_mv(K.copy(), xi)
    vee = np.empty(3)                                                     # (19), R_d = I
    vee[0] = R_EE[2, 1] - R_EE[1, 2]
    vee[1] = R_EE[0, 2] - R_EE[2, 0]
    vee[2] = R_EE[1, 0] - R_EE[0, 1]
    w_dot_d = -0.5 * k_EE * vee - k_wEE * w_EE
    I_w = _mm(R_UAV * J_b, _t(R_UAV))                                      # control.arm_model_terms
    J_w = J[3:].copy()
    J_p = J[:3].copy()
    J_wT = _t(J_w)
    Mx = (M7 - m * _mm(_t(Jp_cm), Jp_cm) - _mm(_mm(J_wT, I_w), J_w)
          + payload * m * _mm(_t(J_p), J_p))
    bias = bias_all[:N] - m * g * Jp_cm[2]
    xdd = np.empty(6)
    xdd[:3] = u[:3]
    xdd[3:] = w_dot_d
    I6 = np.eye(6)
    JT = _t(J)
    JJt = _mm(J, JT) + lam**2 * I6                                        # control.arm_torque
    qdd = _mv(JT, _solve(JJt, xdd.reshape((6, 1)))[:, 0])
    gamma0 = -k_n * (q - q_home) - d_n * qdot
    Minv_Jt = _solve(Mx, JT)
    Lam = _solve(_mm(J, Minv_Jt) + lam**2 * I6, I6)
    tau_nsp = gamma0 - _mv(JT, _mv(Lam, _mv(_t(Minv_Jt), gamma0)))       # (16)
    tau_j = _mv(Mx, qdd) + bias + tau_nsp                                 # (21)
    tau_att = -k_w * w_b - k_att * Phi + u[3:]                            # (7) + Delta tau_att
    ctrl_out[:N] = tau_j
    ctrl_out[N] = m * g
    ctrl_out[N + 1:] = tau_att
    int_r += dt * (r_d - r)
    int_Phi -= dt * Phi
    ud[TICK] += 1.0
    if status == DIVERGED or status == NONFINITE or not np.all(np.isfinite(ctrl_out)):
        ud[STOP] = 1.0


def _struct_offset(struct_address: int, target: int, limit: int = 1 << 22) -> int:
    """Byte offset of the pointer field holding `target` in the struct at `struct_address`, read
    page by page (every pointer field lies inside the struct, so no page past it is read)."""
    page = 4096
    for start in range(0, limit, page):
        words = np.frombuffer((ctypes.c_char * page).from_address(struct_address + start), np.uint64)
        hit = np.flatnonzero(words == np.uint64(target))
        if hit.size:
            return start + 8 * int(hit[0])
    raise RuntimeError("mjData.userdata: its address was not found in the mjData struct")


def _library() -> ctypes.CDLL:
    """MuJoCo's shared library as installed with the Python package (beside it, or in a sibling
    package of the same site folder)."""
    folder = os.path.dirname(mujoco.__file__)
    found = sorted(glob.glob(os.path.join(folder, "libmujoco.so*")))
    found = found or sorted(glob.glob(os.path.join(os.path.dirname(folder), "*", "libmujoco.so*")))
    if not found:
        raise RuntimeError(f"libmujoco.so: not found in or beside {folder}")
    return ctypes.CDLL(found[0])


def model(dt_sim: float = 1e-3) -> mujoco.MjModel:
    """The arm + UAV model of `arm.model` with room for the callback's userdata."""
    xml = arm_model.mjcf(dt_sim).replace("<compiler", f'<size nuserdata="{SIZE}"/>\n  <compiler', 1)
    return mujoco.MjModel.from_xml_string(xml)


class Callback:
    """The compiled control callback; `install()` makes it MuJoCo's `mjcb_control`."""

    def __init__(self) -> None:
        m = model()
        self.ids = arm_model.ids(m)
        d = mujoco.MjData(m)
        self.ud_offset = _struct_offset(d._address, d.userdata.ctypes.data)
        lib = _library()
        full_m = lib.mj_fullM
        full_m.argtypes, full_m.restype = [ctypes.c_void_p] * 3, None
        jac = lib.mj_jac
        jac.argtypes, jac.restype = [ctypes.c_void_p] * 5 + [ctypes.c_int], None
        off, ee_site, ee_body, uav_body = self.ud_offset, self.ids.ee_site, self.ids.ee_body, self.ids.uav_body
        o_jp, o_jr, o_cp, o_cr = (8 * (NV * NV + j * 3 * NV) for j in range(4))
        o_site, o_xipos = 8 * 3 * ee_site, 8 * 3 * uav_body

        @cfunc(types.void(types.voidptr, types.voidptr), nopython=True)
        def control(mp, dp):
            ud_addr = load_i64(address(dp) + off)
            if ud_addr == 0:
                return
            ud = f64_view(ud_addr, SIZE)
            if ud[MAGIC] != MAGIC_VALUE or ud[STOP] != 0.0:
                return
            sc = ud[A0 + 8:A0 + 9].view(np.int64)[0]
            site = ud[A0 + 3:A0 + 4].view(np.int64)[0]
            xip = ud[A0 + 5:A0 + 6].view(np.int64)[0]
            full_m(mp, dp, void_ptr(sc))
            jac(mp, dp, void_ptr(sc + o_jp), void_ptr(sc + o_jr), void_ptr(site + o_site), np.int32(ee_body))
            jac(mp, dp, void_ptr(sc + o_cp), void_ptr(sc + o_cr), void_ptr(xip + o_xipos), np.int32(uav_body))
            tick(ud, ee_site, uav_body)

        self.cfunc = control

    def install(self) -> None:
        mujoco.set_mjcb_control(self.cfunc.ctypes)

    @staticmethod
    def remove() -> None:
        mujoco.set_mjcb_control(None)


def _np(x) -> np.ndarray:
    return np.asarray(x, np.float64)


def prepare(m: mujoco.MjModel, plant: Plant, outer: OuterGains, *, arm: ArmGains | None = None,
            scenario=None, dt_sim: float = 1e-3) -> tuple[mujoco.MjData, np.ndarray]:
    """A fresh MjData for one configuration, its userdata filled, as `rollout_c` starts (n_sub = 1).

    Returns (data, scratch): the scratch array must live as long as the data is stepped."""
    arm = ArmGains.paper() if arm is None else arm
    sc = coerce(scenario)
    mv = moves(sc)
    if mv.shape[0] > S_MAX:
        raise ValueError(f"scenario: at most {S_MAX} set-points here, found {mv.shape[0]}")
    m.opt.timestep = dt_sim
    arm_model.set_plant_c(m, plant)
    i = arm_model.ids(m)
    d = mujoco.MjData(m)
    d.qpos[:] = arm_model.home_qpos(m)
    if np.any(np.asarray(sc.euler0) != 0):
        mujoco.mj_kinematics(m, d)
        q = arm_model.tilted_hinge_quat(np.array(d.xquat[i.uav_body]), np.asarray(sc.euler0, float))
        d.qpos[i.hinge_qpos:i.hinge_qpos + 4] = np.asarray(q)
    scratch = np.zeros(SCRATCH)
    ud = d.userdata
    ud[:] = 0.0
    addr = ud[A0:A0 + len(ADDR)].view(np.int64)
    for j, name in enumerate(ADDR):
        arr = scratch if name == "scratch" else getattr(d, name)
        addr[j] = arr.ctypes.data
    ud[DT] = dt_sim
    ud[K0:K0 + 108] = _np(outer.K).reshape(-1)
    ud[USE_CM] = float(outer.use_cm)
    p = plant
    ud[P0:P0 + 11] = [float(x) for x in (p.m, p.g, p.J_xx, p.J_yy, p.J_zz, p.k_phi, p.k_theta, p.k_psi,
                                         p.k_wx, p.k_wy, p.k_wz)]
    ud[ARM0:ARM0 + 6] = [float(x) for x in (arm.k_EE, arm.k_wEE, arm.lam, arm.k_n, arm.d_n, arm.payload)]
    ud[ARM0 + 6:ARM0 + 13] = _np(arm.q_home)
    ud[SC0], ud[SC0 + 1], ud[SC0 + 2] = mv.shape[0], float(sc.tol), float(sc.timeout)
    ud[SC0 + 3:SC0 + 3 + 3 * mv.shape[0]] = mv.reshape(-1)
    ud[ST0 + 11] = RUNNING
    ud[MAGIC] = MAGIC_VALUE
    return d, scratch


_BAD = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL,
        mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)


def _warned(d: mujoco.MjData) -> bool:
    return any(d.warning[w].number for w in _BAD)


def trajectory(plant: Plant, outer: OuterGains, t_end: float, **kw) -> dict[str, np.ndarray]:
    """One configuration stepped tick by tick (the callback installed), recorded as `rollout_c`
    records it: t, qpos, qvel (the state the tick saw), ctrl, idx, status."""
    m = model(kw.get("dt_sim", 1e-3))
    d, scratch = prepare(m, plant, outer, **kw)
    ud = d.userdata
    out = {k: [] for k in ("t", "qpos", "qvel", "ctrl", "idx", "status")}
    for _ in range(int(round(t_end / m.opt.timestep))):
        out["t"].append(ud[TICK] * ud[DT])
        out["qpos"].append(d.qpos.copy())
        out["qvel"].append(d.qvel.copy())
        mujoco.mj_step(m, d)
        out["ctrl"].append(d.ctrl.copy())
        out["idx"].append(int(ud[ST0 + 10]))
        out["status"].append(int(ud[ST0 + 11]))
        if ud[STOP] != 0.0:
            break
        if _warned(d):
            out["status"][-1] = NONFINITE
            break
    del scratch
    return {k: np.asarray(v) for k, v in out.items()}


def run_config(m: mujoco.MjModel, plant: Plant, outer: OuterGains, ticks: int,
               chunk: int = 250) -> tuple[int, np.ndarray]:
    """Step one configuration for `ticks` control ticks (fewer if it fails), `chunk` ticks per
    `mj_step` call; returns (ticks done, final qpos)."""
    d, scratch = prepare(m, plant, outer)
    ud = d.userdata
    done = 0
    while done < ticks and ud[STOP] == 0.0 and not _warned(d):
        n = min(chunk, ticks - done)
        mujoco.mj_step(m, d, n)  # the GIL is released for all n steps
        done += n
    del scratch
    return int(ud[TICK]), d.qpos.copy()


def configs(n: int, seed: int = 0):
    """n configurations: UAV m, l uniform (as `bench_mjx`), the three controllers in turn."""
    from uavland_jax.arm.control import paper_gains

    rng = np.random.default_rng(seed)
    g = paper_gains()
    names = ("model_free", "coupled_exact", "decoupling")
    return [(Plant.ardrone(m=rng.uniform(0.4, 0.56), l=rng.uniform(0.04, 0.08)), g[names[k % 3]])
            for k in range(n)]


def bench(n_configs: int, ticks: int, threads: int | None = None) -> dict:
    """Closed-loop steps/s of `n_configs` configurations x `ticks` on a pool of `threads` threads
    (default: every host core), one MjModel per thread; warm-up (numba compile) excluded."""
    threads = threads or os.cpu_count() or 1
    cb = Callback()
    cb.install()
    local = threading.local()

    def work(cfg):
        if not hasattr(local, "m"):
            local.m = model()
        return run_config(local.m, *cfg, ticks)[0]

    try:
        cfgs = configs(n_configs)
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(lambda c: run_config(model(), *c, 5), cfgs[:threads]))  # warm-up
            t0 = time.perf_counter()
            steps = sum(pool.map(work, cfgs))
            wall = time.perf_counter() - t0
    finally:
        cb.remove()
    return dict(configs=n_configs, ticks=ticks, threads=threads, steps=steps, wall_s=wall, steps_per_s=steps / wall)
