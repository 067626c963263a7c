"""Grasping on the standalone bus: the grasp job's bars (flexgripper.cli.grasp), the
controller's grip-force estimate (flexgripper.nodes.grasp), GripperCommand semantics
(ControllerNode.on_gripper_goal, on_grip_force) and the device's object services and contact
topics (flexgripper.nodes.gripping), recorded and read back with rosbags.

Two module fixtures carry the cost: ``grasps`` runs the grasp job once per preset (the glass
bead's impact costs ~7e4 contact events, ~30 s; the cell ~3 s), and ``session`` runs one
scripted closed-loop run (~5 s) on a stiff, damped linear-law object whose observations the
other tests check.
"""

import math

import numpy as np
import pytest

from flexgripper import msgs
from flexgripper.cli.grasp import OPEN_GAP, PULL, PULL_FRACTION, run_grasp
from flexgripper.contact import PRESETS
from flexgripper.nodes.grasp import GAP_TOLERANCE
from flexgripper.nodes.params import IDEAL_CONTROLLER, IDEAL_SIM
from flexgripper.standalone import Standalone, controller_parameters, sim_parameters

GRIP = 1e-3                  # [N] the grip force goal on the stiff object
GOAL_GAP = 0.1e-3            # [m] a closing goal's gap, well inside the 0.2 mm object
#: a stiff object that settles quickly: the bead's shape and friction, a linear contact law
#: (2e4 N/m: 50 nm a jaw at 1 mN) and a heavier, well damped mass (few contact events)
STIFF = "{preset: bead, law: linear, stiffness: 2.0e+4, mass: 1.0e-6, damping: 0.1}"
HOLD = 0.08                  # [s] the stiff object held at rest after the goal stalled
CONTACT = ("contact_jaw_r", "contact_jaw_l")


# ------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def grasps():
    """The grasp job (open, place, close to the grip force, hold, pull, release) once for
    each preset: name -> (metrics, trace)."""
    out = {}
    for name in ("bead", "cell"):
        metrics, trace, run = run_grasp(name)
        # the noise of a gap read by the default sensor (the job's): its RMS at the jaws
        trace.gap_noise = run.controller.grasp.jaws.gap_per_c * \
            run.device.measured.instruments.displacement.resolution[0]
        out[name] = (metrics, trace)
    return out


class Script:
    """A closed-loop standalone run with a 1 kHz probe, stepped from the test."""

    def __init__(self, bag):
        # the exact device (object: bead, the default)
        sp = sim_parameters(overrides={"marker_rate": 0.0, **IDEAL_SIM})
        self.run = run = Standalone(params=sp, controller=controller_parameters(
            overrides=IDEAL_CONTROLLER),
                                    record=bag, contact=True)
        self.c, self.g, self.sim = run.controller, run.controller.grasp, run.device.sim
        self.trace = []          # (t, true grip force, estimate, phase, gap) per ms
        self.wrenches = {}       # topic -> [(stamp ns, fx, fy, torque z)]
        self.poses = []          # (stamp ns, x, y)
        self.point_c = []        # stamps [ns]
        name = run.sim_node.resolve
        self.full = {name(t): t for t in CONTACT + ("object_pose", "point_c")}
        run.bus.listen(self._take, topics=list(self.full))
        run.bus.timer(int(1e6), self._tick)     # after the nodes': sees this sample's step

    def _take(self, topic, msg, now_ns):
        short = self.full[topic]
        stamp = msgs.to_ns(msg.header.stamp)
        if short == "point_c":
            self.point_c.append(stamp)
        elif short == "object_pose":
            self.poses.append((stamp, msg.pose.position.x, msg.pose.position.y))
        else:
            w = msg.wrench
            self.wrenches.setdefault(short, []).append(
                (stamp, w.force.x, w.force.y, w.torque.z))

    def _tick(self, now_ns):
        st = self.sim.contact_state()
        c = self.c
        self.trace.append((now_ns * 1e-9, st.grip_force if st else 0.0, self.g.estimate,
                           self.g.phase, self.g.gap(c.y) if c.y is not None else math.nan))

    @property
    def t(self) -> float:
        return self.run.bus.now_ns * 1e-9

    def advance(self, dt):
        self.run.run(self.t + dt)

    def until(self, goal, limit):
        """Step 1 ms at a time until ``goal`` is done; the time it ended [s]."""
        end = self.t + limit
        while not goal.done and self.t < end:
            self.advance(1e-3)
        assert goal.done, f"goal not done within {limit} s: phase {self.g.phase}"
        return self.t

    def call(self, service):
        return self.run.bus.call(self.run.sim_node.resolve(service))

    def place_with(self, obj, position=""):
        """~/place_object with these parameters; (ok, text, object centre or None)."""
        p = self.run.device.params
        p["object"], p["object_position"] = obj, position
        ok, text = self.call("~/place_object")
        st = self.sim.contact_state()
        where = st.position if st else None
        if self.sim.placed:
            self.call("~/remove_object")
        return ok, text, where


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """One scripted run; what it observed, by name (``s.obs``)."""
    bag = tmp_path_factory.mktemp("grasp") / "bag"
    s = Script(bag)
    o = s.obs = {}
    s.advance(0.002)                                   # at rest: the jaws closed
    o["gap_rest"] = s.g.gap(s.c.y)
    o["refused"] = s.c.on_gripper_goal(GOAL_GAP, 0.0)
    o["place_closed"] = s.call("~/place_object")
    o["release_none"] = s.call("~/release_object")
    o["remove_none"] = s.call("~/remove_object")
    o["open"] = opening = s.c.on_gripper_goal(OPEN_GAP, 0.0)
    o["open_done_t"] = s.until(opening, 0.06)
    o["open_gap"] = s.g.gap(s.c.y)
    s.advance(0.005)
    o["open_gap_later"] = s.g.gap(s.c.y)
    o["open_phase"] = s.g.phase
    # the object parameters, with the jaws open and nothing placed
    o["bad_linear"] = s.place_with("{preset: bead, law: linear, stiffness: -1}")
    o["bad_hertz"] = s.place_with("{preset: bead, stiffness: -1}")
    o["bad_preset"] = s.place_with("no such preset")
    o["bad_position"] = s.place_with("bead", "[0, nine]")
    o["at_9_4"] = s.place_with("bead", "[0, 9.4e-3]")
    o["stamps_before"] = len(s.wrenches.get("contact_jaw_r", []))
    # the stiff object, in the middle of the gap, let go by its holder
    p = s.run.device.params
    p["object"], p["object_position"] = STIFF, ""
    o["place_open"] = s.call("~/place_object")
    o["placed_ns"] = s.run.bus.now_ns
    o["release"] = s.call("~/release_object")
    # a closing goal, preempted 5 ms later (still 10 um from the object) by the real one
    o["first"] = s.c.on_gripper_goal(GOAL_GAP, 0.5 * GRIP)
    s.advance(0.005)
    o["first_phase"] = s.g.phase
    o["close"] = close = s.c.on_gripper_goal(GOAL_GAP, GRIP)
    o["close_t0"] = s.t
    o["close_done_t"] = s.until(close, 0.3)
    o["close_gap"] = s.g.gap(s.c.y)
    s.advance(HOLD)
    st = s.sim.contact_state()
    o["rest_true"], o["rest_estimate"] = st.grip_force, s.g.estimate
    o["rest_normals"] = [j.normal for j in st.jaws]
    o["rest_tangentials"] = [j.tangential for j in st.jaws]
    o["rest_points"] = [j.point for j in st.jaws]
    o["rest_ns"] = s.run.bus.now_ns
    # grip_force_setpoint: <= 0 lets go, > 0 closes again
    o["let_go"] = s.c.on_grip_force(msgs.Float64(data=0.0))
    o["let_go_phase"] = s.g.phase
    s.advance(0.08)        # released, the jaws ring at the 1 % damped lever mode ~40 ms
    o["let_go_after"] = (s.g.phase, s.sim.contact_state().grip_force, s.g.estimate)
    o["regrip"] = s.c.on_grip_force(msgs.Float64(data=0.5 * GRIP))
    o["regrip_phase"] = s.g.phase
    s.advance(0.002)
    s.run.close()
    s.bag = s.run.bag_path
    return s


def _trace(s):
    t, F, E, phase, gap = zip(*s.trace)
    return np.array(t), np.array(F), np.array(E), np.array(phase), np.array(gap)


# ------------------------------------------------------------------ 1. the grasp job
def test_bead_grasp_meets_the_bars(grasps):
    """The glass bead at 1 mN: overshoot <= 10 % (measured 1.8 %), 2 % settling <= 20 ms
    (17 ms), steady error <= 1 % (6e-7), hinge stress and contact pressure below yield
    (0.16, 0.70), and no slip under half the friction limit (2.9 nm). The pull, shared by
    the two jaws, uses half of the friction (53 %: the grip stands a little below 1 mN); the
    impact's one-jaw bounces before it, which may pass the limit for an instant (2.3 on some
    machines: the ~1e5 events follow the last bits of the BLAS), are not the pull's."""
    m, _ = grasps["bead"]
    assert m["object"] == "bead" and m["grip_force"] == pytest.approx(1e-3)
    assert m["overshoot"] <= 0.10
    assert m["settling"] <= 0.020
    assert m["steady_error"] <= 0.01
    assert m["peak_stress_ratio"] < 1.0
    assert m["jaw_yield_ratio"] < 1.0
    assert not m["crushed"]
    assert m["pull"] == pytest.approx(0.5 * 2 * PRESETS["bead"]["friction"] * 1e-3)
    assert m["slip"] < 1e-8
    assert m["friction_used"] == pytest.approx(PULL_FRACTION, rel=0.15)
    assert m["events"] > 1000                      # the impact really was resolved


def test_cell_grasp_does_not_crush_or_yield(grasps):
    """The soft cell at 20 uN: compression below its preset's crush strain 0.3 (measured
    0.17), not crushed, hinges and jaw surface below yield."""
    m, _ = grasps["cell"]
    assert m["object"] == "cell"
    assert 0.0 < m["compression"] < PRESETS["cell"]["crush_strain"]
    assert not m["crushed"]
    assert m["peak_stress_ratio"] < 1.0
    assert m["jaw_yield_ratio"] < 1.0


@pytest.mark.parametrize("name", ["bead", "cell"])
def test_grasp_goal_stalls_on_the_object(grasps, name):
    """GripperCommand's convention: the close (to a 0.1 mm gap) ends stalled on the object,
    not reached. The trace goes approach -> force (contact found) with no 'idle' (a reached
    goal) between, and while the force is held the jaws stand at the object's 0.2 mm less
    its compression, far from the goal's gap."""
    _, tr = grasps[name]
    phases = [p for i, p in enumerate(tr.phase) if i == 0 or tr.phase[i - 1] != p]
    k = phases.index("approach")
    # approach, force, then the grip let go under force control before the jaws open
    assert phases[k:k + 4] == ["approach", "force", "release", "open"]
    gap = np.array(tr.gap)[np.array(tr.phase) == "force"]
    d = PRESETS[name]["diameter"]
    assert gap.min() > GOAL_GAP + 10 * GAP_TOLERANCE
    # on the object, pressing (as far as the sensor's noise tells)
    assert 0.5 * d < gap.min() and gap.max() <= d + 5 * tr.gap_noise


def test_closing_goal_ends_stalled_holding_the_object(session):
    """The scripted close: done with stalled True, reached_goal False, 'holding the object',
    the gap 0.2 mm less the two 50 nm indentations, the grip kept in the force phase."""
    o = session.obs
    g = o["close"]
    assert g.done and g.stalled and not g.reached_goal
    assert g.message == "holding the object"
    assert o["close_gap"] == pytest.approx(0.2e-3 - 2 * GRIP / 2e4, abs=0.2e-6)
    assert o["close_gap"] - GOAL_GAP > 0.09e-3


# ----------------------------------------------------------- 2. the grip-force estimate
def test_grip_force_estimate_is_exact_at_rest(session, grasps):
    """No force sensor: the controller's estimate from point C and its command (y = K f +
    C_cc N) equals the device's true mean normal force at rest: on the stiff linear object
    80 ms after the goal stalled to 3e-9 (relative); on the glass bead in the 10 ms before
    the pull to 1.3e-5.

    While the force rises it is not exact. In the approach (the free-air prediction's
    residual, the jaws moving) it is off by up to 4.4 % of the goal's force at the first
    touch and by ~1 % as the jaws press on; once in the force phase (the static relation)
    it stays within 0.1 % of the true force while the reference rises over 10 ms. On the
    bead the impact rings the jaws and the error reaches 14 % of the goal (the job's
    estimate_error_max)."""
    o = session.obs
    assert o["rest_true"] == pytest.approx(GRIP, rel=1e-3)        # the goal was held
    assert abs(o["rest_estimate"] / o["rest_true"] - 1) < 1e-6    # measured 2.9e-9
    t, F, E, phase, _ = _trace(session)
    rising = (F > 0) & (t <= o["close_done_t"])
    approach, force = rising & (phase == "approach"), rising & (phase == "force")
    assert approach.sum() > 10 and force.sum() > 10
    assert F[force].max() - F[force].min() > 0.4 * GRIP           # it did rise in there
    err_approach = np.abs(E[approach] - F[approach]).max() / GRIP
    err_force = np.abs(E[force] - F[force]).max() / GRIP
    assert 1e-3 < err_approach < 0.10                             # measured 0.044
    assert err_force < 0.005                                      # measured 8e-4
    # the bead, at rest under the grip before the pull (PULL s before the release)
    m, tr = grasps["bead"]
    bt, bF, bE = np.array(tr.t), np.array(tr.force), np.array(tr.estimate)
    t_release = bt[np.flatnonzero(np.array(tr.phase) == "force")[-1]]
    rest = (bt > t_release - PULL - 0.012) & (bt < t_release - PULL - 0.002)
    assert rest.sum() >= 8
    assert np.abs(bE[rest] / bF[rest] - 1).max() < 0.01           # measured 1.3e-5
    assert m["estimate_error_max"] > 0.02          # the impact is where it is not exact


# --------------------------------------------------------- 3. GripperCommand semantics
def test_closing_goal_without_effort_is_refused(session):
    o = session.obs
    g = o["refused"]
    assert g.done and not g.reached_goal and not g.stalled
    assert g.message.startswith("refused") and "max_effort" in g.message


def test_opening_goal_reaches_the_gap(session):
    """From rest (0.15 mm) to 0.22 mm: reached, not stalled, within 1 um, and it stays."""
    o = session.obs
    assert o["gap_rest"] == pytest.approx(0.15e-3, abs=1e-9)
    g = o["open"]
    assert g.done and g.reached_goal and not g.stalled
    assert g.message == "reached the gap"
    assert abs(o["open_gap"] - OPEN_GAP) <= 1e-6
    assert abs(o["open_gap_later"] - OPEN_GAP) <= 1e-6
    assert o["open_phase"] == "idle"
    assert o["open_done_t"] < 0.05


def test_a_new_goal_preempts_the_running_one(session):
    o = session.obs
    first = o["first"]
    assert o["first_phase"] == "approach"
    assert first.done and not first.reached_goal and not first.stalled
    assert first.message.startswith("preempted")
    assert o["close"].stalled                       # the new one went on to hold


# ------------------------------------------------------------ 4. the object services
def test_place_refused_while_the_jaws_are_closed(session):
    """At rest the faces are 0.15 mm apart: a 0.2 mm bead would overlap each by 25 um."""
    ok, text = session.obs["place_closed"]
    assert ok is False
    assert "object.position" in text and "overlap" in text
    assert "25 um" in text and "jaw_r" in text and "jaw_l" in text
    ok, text = session.obs["place_open"]
    assert ok is True and text.startswith("placed")


def test_release_and_remove_need_an_object(session):
    o = session.obs
    assert o["release_none"] == (False, "no object is placed")
    assert o["remove_none"] == (False, "no object is placed")
    assert o["release"][0] is True


def test_contact_topics_every_sample_once_placed(session):
    """From the placement on, each point-C sample has contact_jaw_r, contact_jaw_l and
    object_pose with its stamp; before it (and for the probes placed and removed at once)
    none."""
    s = session
    o = s.obs
    assert o["stamps_before"] == 0 and len(s.point_c) > 20
    after = [st for st in s.point_c if st > o["placed_ns"]]
    assert len(after) > 100
    for topic in CONTACT:
        assert [st for st, *_ in s.wrenches[topic]] == after
    assert [st for st, *_ in s.poses] == after


def test_contact_wrench_is_the_jaw_force_on_the_object(session):
    """At rest (held at 1 mN, the holder let go, no pull) the force on the object from
    jaw_r points to -x, from jaw_l to +x, each of the jaw's normal force; they balance;
    torque z is r x F about gripper_base's origin with r the contact point: the jaw's face
    (x = +-0.075 mm) at the height the object was placed at (the model's contact point; the
    object has moved by under a micrometre since, 3e-5 of the moment arm)."""
    s = session
    o = s.obs
    faces = {j.name: j for j in s.run.model.spec.jaws}
    # placed in the middle of the gap: the faces' mid-height, where each is touched
    y_mid = float(np.mean([0.5 * (j.a[1] + j.b[1]) for j in faces.values()]))
    y_obj = {st: y for st, _, y in s.poses}
    rest = {}
    for topic, sign, N in zip(CONTACT, (-1.0, 1.0), o["rest_normals"]):
        rows = {st: (fx, fy, tz) for st, fx, fy, tz in s.wrenches[topic]}
        fx, fy, tz = rows[o["rest_ns"]]
        rest[topic] = (fx, fy)
        assert fx == pytest.approx(sign * N, rel=1e-12)
        assert fx == pytest.approx(sign * GRIP, rel=1e-3)
        assert abs(fy) < 1e-3 * GRIP
        # every sample in contact: the moment about the origin of F at the contact point
        x_face = faces[topic.removeprefix("contact_")].a[0]
        pressed = [(st, *v) for st, v in rows.items() if abs(v[0]) > 1e-4 * GRIP]
        assert len(pressed) > 50
        for st, px, py, pz in pressed:
            assert pz == pytest.approx(x_face * py - y_mid * px, rel=1e-12, abs=1e-20)
            # the object itself has moved by less than a micrometre since
            assert pz == pytest.approx(x_face * py - y_obj[st] * px, rel=1e-4)
        assert tz == pytest.approx(-9.305e-3 * fx, rel=1e-3)
    assert o["rest_points"] == [pytest.approx((j.a[0], y_mid), abs=1e-15)
                                for j in faces.values()]
    (frx, fry), (flx, fly) = rest.values()
    assert abs(frx + flx) < 1e-6 * GRIP and abs(fry + fly) < 1e-6 * GRIP
    # the faces' arc drags it 0.25 um up (friction) as they close on it
    assert y_obj[o["rest_ns"]] == pytest.approx(y_mid, abs=1e-6)


def test_recording_holds_the_contact_topics(session):
    """The bag (contact=True) read by rosbags' AnyReader with the Jazzy typestore holds
    contact_jaw_r, contact_jaw_l and object_pose with the values the bus carried."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    s = session
    wanted = {f"/gripper/{t}": t for t in CONTACT + ("object_pose",)}
    got = {t: [] for t in wanted.values()}
    with AnyReader([s.bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic in wanted]
        assert {c.topic for c in conns} == set(wanted)
        for c in conns:
            assert c.msgtype == ("geometry_msgs/msg/PoseStamped" if c.topic.endswith("pose")
                                 else "geometry_msgs/msg/WrenchStamped")
        for conn, _, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, conn.msgtype)
            assert m.header.frame_id == "gripper_base"
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            short = wanted[conn.topic]
            if short == "object_pose":
                got[short].append((stamp, m.pose.position.x, m.pose.position.y))
            else:
                w = m.wrench
                got[short].append((stamp, w.force.x, w.force.y, w.torque.z))
    for topic in CONTACT:
        assert sorted(got[topic]) == sorted(s.wrenches[topic])
        assert max(abs(fx) for _, fx, _, _ in got[topic]) > 0.9 * GRIP
    assert sorted(got["object_pose"]) == sorted(s.poses)


# ------------------------------------------------------------ 5. the object parameter
def test_bad_object_parameter_is_refused_with_its_field(session):
    o = session.obs
    ok, text, _ = o["bad_linear"]
    assert ok is False and text.startswith("not placed") and "stiffness" in text
    ok, text, _ = o["bad_preset"]
    assert ok is False and "preset" in text and "no such preset" in text
    ok, text, _ = o["bad_position"]
    assert ok is False and "object_position" in text


def test_negative_stiffness_is_refused_under_any_law(session):
    ok, text, _ = session.obs["bad_hertz"]
    assert ok is False and "stiffness" in text


def test_object_position_places_the_object_there(session):
    ok, text, where = session.obs["at_9_4"]
    assert ok is True
    assert where == pytest.approx((0.0, 9.4e-3), abs=1e-12)
    assert "9.4e-03" in text or "0.0094" in text


# ------------------------------------------------------------ 6. grip_force_setpoint
def test_grip_force_setpoint_closes_and_releases(session):
    """F <= 0 ends the force loop: an opening goal (effort 0) just beyond the present gap, phase
    'open', then 'idle' once there (reached); F > 0 starts a close (phase 'approach') to
    that grip force, position 0."""
    o = session.obs
    let_go = o["let_go"]
    assert o["let_go_phase"] == "release"        # the grip force goes first, then the gap
    assert let_go.effort == 0.0 and let_go.position >= o["close_gap"]
    assert o["close"].stalled                       # the held goal stays as it ended
    phase, _, _ = o["let_go_after"]
    assert phase == "idle" and let_go.done and let_go.reached_goal
    regrip = o["regrip"]
    assert o["regrip_phase"] == "approach"
    assert not regrip.done and regrip.effort == pytest.approx(0.5 * GRIP)
    assert regrip.position == 0.0


def test_zero_grip_force_setpoint_lets_go_of_the_object(session):
    _, force, _ = session.obs["let_go_after"]
    assert force < 0.1 * GRIP


# ------------------------------------------------------------ goals that cannot go on
@pytest.fixture(scope="module")
def empty_run():
    """The closed loop with no object: open to 0.22 mm first."""
    from flexgripper.standalone import Standalone, controller_parameters, sim_parameters

    run = Standalone(params=sim_parameters(overrides={"marker_rate": 0.0, **IDEAL_SIM}),
                     controller=controller_parameters(overrides=IDEAL_CONTROLLER))
    run.controller.on_gripper_goal(0.22e-3, 0.0)
    run.run(0.03)
    return run


def test_a_refused_goal_leaves_the_running_one(empty_run):
    """A refused goal (closing with no grip force) changes nothing: the running close goes
    on, still reported."""
    run = empty_run
    c = run.controller
    closing = c.on_gripper_goal(0.19e-3, 1e-3)
    run.run(run.bus.now_ns * 1e-9 + 0.005)
    refused = c.on_gripper_goal(0.1e-3, 0.0)
    assert refused.done and refused.message.startswith("refused")
    assert not closing.done and c.grasp.goal is closing and c.grasp.phase == "approach"


def test_a_close_that_meets_nothing_ends_aborted(empty_run):
    """No object, a goal gap the normally-closed jaws cannot reach (0.1 mm against their
    0.15 mm at rest, the piezo only pushing): the goal ends aborted, saying so, once the
    actuator has sat at its limit for STUCK_TIME, instead of running until cancelled."""
    run = empty_run
    c = run.controller
    goal = c.on_gripper_goal(0.1e-3, 1e-3)
    t0 = run.bus.now_ns * 1e-9
    run.run(t0 + 0.5)
    assert goal.done and not goal.reached_goal and not goal.stalled
    assert "touching nothing" in goal.message
    assert c.grasp.gap(c.y) == pytest.approx(0.15e-3, abs=2e-6)


def _placed_stiff_object():
    """The closed loop, opened to 0.22 mm, the stiff object placed between the jaws."""
    from flexgripper.standalone import Standalone, controller_parameters, sim_parameters

    run = Standalone(params=sim_parameters(overrides={"object": STIFF}),
                     controller=controller_parameters())
    c = run.controller
    c.on_gripper_goal(0.22e-3, 0.0)
    run.run(0.025)
    assert run.bus.call(run.sim_node.resolve("~/place_object"))[0]
    return run


def test_grip_markers_show_the_object_and_its_forces():
    """While an object is held the markers carry a second MarkerArray (namespace grip):
    the object at its pose and size, one arrow per jaw from its contact point displaced
    with the drawing's exaggeration along the force on the object (inward), and the grip
    force as text."""
    run = _placed_stiff_object()
    c = run.controller
    c.on_gripper_goal(GOAL_GAP, GRIP)
    run.run(0.2)
    (_, mech), (_, grip) = run.device.markers(run.bus.now_ns)
    assert isinstance(mech, bytes)                      # the mechanism's CDR template
    kinds = {mk.type: mk for mk in grip.markers}
    M = type(grip.markers[0])
    st = run.device.sim.contact_state()
    sphere, text = kinds[M.SPHERE], kinds[M.TEXT_VIEW_FACING]
    assert (sphere.pose.position.x, sphere.pose.position.y) == pytest.approx(st.position)
    assert sphere.scale.x == pytest.approx(0.2e-3)
    assert f"{st.grip_force * 1e3:.3g} mN" in text.text
    arrows = [mk for mk in grip.markers if mk.type == M.ARROW]
    assert len(arrows) == 2
    for mk, j in zip(arrows, st.jaws):
        a, b = mk.points
        d = np.array([b.x - a.x, b.y - a.y])
        assert d @ np.asarray(j.normal_dir) > 0.9 * np.linalg.norm(d)   # into the object
        # the start: the contact point moved 50x its jaw's displacement (tens of um here)
        assert abs(a.x - j.point[0]) > 1e-6 and abs(a.y - j.point[1]) < 1e-3


def test_a_chattering_contact_removes_the_object_not_the_device(monkeypatch):
    """A step refused for chattering (more events than MAX_EVENTS) must not stop the
    device: the object is removed with an error logged, and the step is the free one."""
    import flexgripper.contact.simulator as S

    run = _placed_stiff_object()
    c = run.controller
    monkeypatch.setattr(S, "MAX_EVENTS", 0)          # the first event is one too many
    c.on_gripper_goal(GOAL_GAP, GRIP)
    run.run(0.2)
    assert not run.device.sim.placed
    assert run.device.sim.time == pytest.approx(0.2, abs=1e-9)
    errors = [text for _, node, level, text in run.log.logs if level == "error"]
    assert any("chattering" in t and "removed" in t for t in errors)


def test_the_grasp_job_takes_the_runs_mechanism_and_parameters(monkeypatch, tmp_path):
    """flexgripper run --scenario grasp builds its device from --mechanism and the run's
    sim and controller parameters (it once ran the installed gripper whatever was given)."""
    import flexgripper.standalone as standalone
    from flexgripper.cli import main

    seen = {}

    class Stop(Exception):
        pass

    def fake(mechanism=None, params=None, controller=None, **kw):
        seen.update(mechanism=mechanism, params=params, controller=controller, **kw)
        raise Stop

    monkeypatch.setattr(standalone, "Standalone", fake)
    with pytest.raises(Stop):
        main(["run", "--scenario", "grasp", "--object", "bead", "--no-record",
              "--mechanism", "gripper_thin.yaml", "--rate", "2000", "--estimator", "kalman"])
    assert seen["mechanism"] == "gripper_thin.yaml"
    assert seen["params"]["publish_rate"] == 2000.0 and seen["params"]["object"] == "bead"
    assert seen["controller"]["control_rate"] == 2000.0
    assert seen["controller"]["estimator"] == "kalman"
    from flexgripper.paths import config_path

    faster = tmp_path / "controller.yaml"            # a faster loop from its file: the device
    faster.write_text(config_path("controller.yaml").read_text().replace(   # keeps up
        "control_rate: 1000.0", "control_rate: 2000.0"))
    with pytest.raises(Stop):
        main(["run", "--scenario", "grasp", "--object", "bead", "--no-record",
              "--controller-params", str(faster)])
    assert seen["params"]["publish_rate"] == 2000.0 == seen["controller"]["control_rate"]
    bag = tmp_path / "g"
    (tmp_path / "g_bead").mkdir()                    # an earlier grasp's bag: --overwrite
    (tmp_path / "g_bead" / "metadata.yaml").write_text("x")     # lets it be replaced
    with pytest.raises(Stop):
        main(["run", "--scenario", "grasp", "--object", "bead", "--record", str(bag),
              "--overwrite"])
    assert seen["record"] == f"{bag}_bead" and seen["overwrite"] is True


def test_the_grasp_job_refuses_a_mechanism_without_jaws(capsys, tmp_path):
    """... before it begins a bag (a bag folder left would need --overwrite next time)."""
    from flexgripper.cli import main

    assert main(["run", "--scenario", "grasp", "--object", "bead", "--no-record",
                 "--mechanism", "fourbar"]) == 2
    assert "has no jaws to grip with" in capsys.readouterr().err
    assert main(["run", "--scenario", "grasp", "--object", "bead", "--record",
                 str(tmp_path / "b"), "--mechanism", "fourbar"]) == 2
    assert "has no jaws to grip with" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_the_free_air_models_step_of_order_two_is_the_comprehensions_to_the_bit():
    """GraspLogic's model step written out for order two against the comprehension of
    sum()s it stands for (any other order's), on random models, states and commands,
    signed zeros too."""
    from operator import mul

    from flexgripper.nodes.grasp import _model_step

    rng = np.random.default_rng(5)
    for _ in range(2000):
        A = (rng.normal(size=(2, 2)) * 10.0 ** rng.integers(-3, 3)).tolist()
        B, C = rng.normal(size=2).tolist(), rng.normal(size=2).tolist()
        D = float(rng.choice([0.0, -0.0, rng.normal()]))
        x = [float(v) for v in rng.choice([0.0, -0.0, 1e-9, rng.normal()], size=2)]
        u = float(rng.choice([0.0, -0.0, rng.normal() * 0.1]))
        want = [sum(map(mul, row, x)) + b * u for row, b in zip(A, B)]
        want_y = sum(map(mul, C, want)) + D * u
        got, got_y = _model_step(A, B, C, D)(x, u)
        assert np.array_equal(np.array(got).view(np.int64), np.array(want).view(np.int64))
        assert np.float64(got_y).view(np.int64) == np.float64(want_y).view(np.int64)
