"""An object between the jaws (flexgripper.contact): unilateral contact stepped exactly piece
by piece, events located inside steps, checked against independent solutions.

The gripper's jaws are normally closed (faces at x = +-75 um); a piezo force of OPEN = 0.06 N
opens each jaw about 41 um at y = 9.305 mm, leaving a centred 0.2 mm bead 16 um clear of each
face. A 1e-8 kg glass bead has MHz modes (slow to follow through bounces), so most tests use a
heavier object (1e-5 kg) with a linear law; the Hertz law is tested where it matters.
"""

import copy
import re
from collections import namedtuple

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, fsolve

from flexgripper.contact import ContactSimulator, parse_object
from flexgripper.contact.events import earliest_zero
from flexgripper.dynamics import Engine
from flexgripper.errors import InputError
from flexgripper.mechanism.assembly import assemble
from flexgripper.mechanism.description import load_mechanism
from flexgripper.paths import config_path

OPEN = 0.06          # [N] piezo force holding the jaws open
Y_CONTACT = 9.305e-3  # [m] height of a centred object (the default placement)

Device = namedtuple("Device", "spec model engine")


# ---------------------------------------------------------------------- helpers
def simulator(dev, engine=None):
    return ContactSimulator((engine or dev.engine).new(), dev.spec.jaws, dev.spec.material,
                            dev.spec.plate_thickness)


def opened(dev, settle=300):
    """A simulator with the jaws opened by OPEN and left to settle ``settle`` ms."""
    cs = simulator(dev)
    cs.set_force([OPEN])
    for _ in range(settle):
        cs.step(1e-3)
    return cs


def at_rest_open(dev, engine, modal_velocity=0.0, force=OPEN):
    """Jaws held open by ``force`` exactly at their static state (an undamped mechanism
    never settles), plus a rattle: every integrated mode's velocity ``modal_velocity``.
    Returns the simulator and the static modal coordinates."""
    cs = simulator(dev, engine)
    f = np.array([force])
    cs.set_force(f)
    m = engine.size
    qs = engine.modal_input @ f / engine.omega ** 2
    cs.sim.z[:m] = qs
    cs.sim.z[m:2 * m] = modal_velocity
    return cs, qs


def heavy(**fields):
    """A 1e-5 kg, 0.2 mm object with a linear law, no friction, no damping, no holder."""
    spec = {"preset": "bead", "mass": 1e-5, "law": "linear", "stiffness": 2e4,
            "damping": 0.0, "friction": 0.0, "holder": None}
    spec.update(fields)
    return parse_object(spec)


def grip(dev, obj):
    """Open, place ``obj`` centred, release it, ramp the piezo down over 50 ms, hold 300 ms."""
    cs = opened(dev, 200)
    cs.place(obj)
    cs.release()
    for i in range(50):
        cs.set_force([OPEN * (1.0 - (i + 1) / 50)])
        cs.step(1e-3)
    for _ in range(300):
        cs.step(1e-3)
    return cs


def after(cs, duration):
    """A copy of ``cs`` advanced by one step of ``duration`` [s] (any step is exact)."""
    c = copy.deepcopy(cs)
    c.step(duration)
    return c


def point(cs, name):
    """(ux, uy, theta) of an output point now, the contact loads' static part included."""
    eng = cs.engine
    return cs.output_vector()[eng.output_rows(("pos", name))]


def normals(cs):
    return np.array([j.normal for j in cs.contact_state().jaws])


def states(cs):
    return [j.state for j in cs.contact_state().jaws]


def contact_loads(dev, cs):
    """The generalised forces (ndof, 2J) of unit contact forces [N_k, T_k] on the object."""
    G = np.hstack([dev.model.outputs[j.output].T for j in dev.spec.jaws])
    return G @ cs.cm.E


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def device():
    spec = load_mechanism(config_path("gripper.yaml"))
    model = assemble(spec)
    return Device(spec, model, Engine.build(model))


@pytest.fixture(scope="module")
def undamped(tmp_path_factory):
    """The gripper with no structural damping at all (a modal ratio of 0)."""
    text = config_path("gripper.yaml").read_text()
    edited = re.sub(r"^damping:.*$", "damping: {model: modal, ratios: 0.0}", text, flags=re.M)
    assert edited != text
    path = tmp_path_factory.mktemp("undamped") / "gripper.yaml"
    path.write_text(edited)
    spec = load_mechanism(path)
    model = assemble(spec)
    assert np.all(model.damping_ratios == 0.0)
    return Device(spec, model, Engine.build(model))


@pytest.fixture(scope="module")
def grip_linear(device):
    return grip(device, heavy(damping=0.05))


@pytest.fixture(scope="module")
def grip_hertz(device):
    # the bead's own Hertz law; friction 0 makes the static grip unique (with stick friction
    # the tangential forces depend on the history); contact damping stops the bounces
    return grip(device, parse_object({"preset": "bead", "friction": 0.0, "damping": 1.0,
                                      "holder": None}))


@pytest.fixture(scope="module", params=["linear", "hertz"])
def gripped(request):
    return request.getfixturevalue(f"grip_{request.param}")


# ---------------------------------------------------------------------- 1. static grip
def static_grip(dev, cs, force=None):
    """The full static problem of the released grip, K u = G lambda, solved directly: the
    normal forces N_k = force(penetration_k) (None: the object's linear law, solved as a
    linear system), no friction, the object at rest (its forces balance). Returns (N per
    jaw, the nodal displacements u)."""
    cm = cs.cm
    G = contact_loads(dev, cs)
    KiG = np.linalg.solve(dev.model.K, G)
    iN = np.arange(0, 2 * cm.J, 2)
    C = (G.T @ KiG)[np.ix_(iN, iN)]                  # normal compliance of the jaws
    nx = np.array([j.normal[0] for j in dev.spec.jaws])
    # penetration_k = -(gap0_k + n_k.(s - w_k)) = -(gap0 + nx s_x + C N)_k
    if force is None:                                # N = k penetration, sum n N = 0
        k = cm.obj.stiffness
        A = np.zeros((cm.J + 1, cm.J + 1))
        A[:cm.J, :cm.J] = np.eye(cm.J) + k * C
        A[:cm.J, cm.J] = k * nx
        A[cm.J, :cm.J] = nx
        N = np.linalg.solve(A, np.append(-k * cm.gap0, 0.0))[:cm.J]
    else:
        def residual(z):                             # in mN and um
            N, sx = 1e-3 * z[:-1], 1e-6 * z[-1]
            pen = -(cm.gap0 + nx * sx + C @ N)
            return np.append(1e3 * (N - [force(p) for p in pen]), 1e3 * (nx @ N))

        z = fsolve(residual, np.append(np.full(cm.J, 1.0), 0.0), xtol=1e-12)
        assert np.abs(residual(z)).max() < 1e-9     # [mN]
        N = 1e-3 * z[:-1]
    lam = np.zeros(2 * cm.J)
    lam[iN] = N
    return N, KiG @ lam


def test_contact_loads_act_at_the_contact_points(device, grip_linear):
    """Each contact force acts on its jaw at the face point opposite the object's centre:
    its generalised load at the jaw's output point is -(d_x, d_y, moment arm x d)."""
    cs = grip_linear
    E = np.zeros_like(cs.cm.E)
    for k, jaw in enumerate(device.spec.jaws):
        o = next(o.point for o in device.spec.outputs if o.name == jaw.output)
        dx, dy = jaw.a[0] - o[0], Y_CONTACT - o[1]          # the faces are vertical
        for col, d in ((2 * k, jaw.normal), (2 * k + 1, jaw.tangent)):
            E[3 * k:3 * k + 3, col] = -np.array([d[0], d[1], dx * d[1] - dy * d[0]])
    np.testing.assert_allclose(cs.cm.E, E, rtol=0, atol=1e-15)
    np.testing.assert_allclose(cs.cm.gap0, [-25e-6, -25e-6], rtol=1e-12)


def test_linear_grip_equals_the_direct_static_solution(device, grip_linear):
    """Released actuator, linear law: after settling, each jaw's normal force and point C
    are the solution of K u = G lambda with N = k x penetration (linear, solved directly)."""
    cs = grip_linear
    k = cs.cm.obj.stiffness
    N, u = static_grip(device, cs)
    assert states(cs) == ["touching", "touching"]
    assert 2.0e-3 < N[0] < 2.3e-3                   # about 2.17 mN
    np.testing.assert_allclose(normals(cs), N, rtol=1e-6)          # measured 3e-9
    assert all(j.tangential == 0.0 for j in cs.contact_state().jaws)
    C = device.model.outputs["C"] @ u
    np.testing.assert_allclose(point(cs, "C"), C, rtol=1e-6)
    np.testing.assert_allclose(cs.penetrations(), N / k, rtol=1e-6)


def test_hertz_grip_equals_the_direct_static_solution(device, grip_hertz):
    """The bead's Hertz law: the grip matches the static problem solved with Hertz's closed
    form (law.force) to the interpolant's error (<= 0.023 % in force; measured 1.4e-7), and
    the one solved with the interpolant itself to round-off."""
    cs = grip_hertz
    law = cs.cm.laws[0]

    def interpolant(p):
        if p <= 0.0:
            return 0.0
        b = law.bin_of(p)
        return float(law.slope[b] * p + law.offset[b])

    N_closed, u = static_grip(device, cs, law.force)
    N_interp, _ = static_grip(device, cs, interpolant)
    assert states(cs) == ["touching", "touching"]
    assert 2.0e-3 < N_closed[0] < 2.3e-3
    np.testing.assert_allclose(normals(cs), N_closed, rtol=2.3e-4)
    np.testing.assert_allclose(normals(cs), N_interp, rtol=1e-9)   # measured 9e-14
    np.testing.assert_allclose(point(cs, "C"), device.model.outputs["C"] @ u, rtol=2.3e-4)


# ---------------------------------------------------------------------- 2. event location
THROW = 0.05         # [m/s] toward jaw_r (+x)

Reference = namedtuple("Reference", "touch part peak_time peak_force velocity")


def reference_impact(cs, k):
    """An independent fine integration (scipy's DOP853, events) of the same first-order
    system, x' = A0 x + B0 u + Bl lambda, built from ``cs.cm``: free until the gap of jaw_r
    closes, then N = -k gap / (1 + k D) (the law in series with the loads' residual
    flexibility D) until it opens again. Times from now [s]."""
    cm = cs.cm
    m = cm.m
    x0 = np.concatenate([cs.sim.z[:2 * m], cs.x_obj])
    u = np.zeros(cm.nu)
    u[:cm.na] = cs.sim.command
    u[cm.one] = 1.0
    keff = k / (1.0 + k * cm.Dl[0, 0])

    def gap(x, j=0):
        return cm.gap0[j] + cm.Rx[2 * j] @ x + cm.Ru[2 * j] @ u

    def rhs(contact):
        def f(t, x):
            lam = np.zeros(2 * cm.J)
            if contact:
                lam[0] = -keff * gap(x)
            return cm.A0 @ x + cm.B0 @ u + cm.Bl @ lam
        return f

    def event(fun, direction, terminal=True):
        fun.direction, fun.terminal = direction, terminal
        return fun

    scale = np.concatenate([np.full(m, 1e-7), np.full(m, 1e-3), [1e-5, 1e-5, 0.05, 0.05]])
    opts = dict(method="DOP853", rtol=1e-12, atol=1e-12 * scale)
    flight = solve_ivp(rhs(False), (0.0, 1e-3), x0, events=[
        event(lambda t, x: gap(x, 0), -1), event(lambda t, x: gap(x, 1), -1)], **opts)
    assert flight.t_events[1].size == 0 and flight.t_events[0].size == 1
    touch, xt = flight.t_events[0][0], flight.y_events[0][0]
    f = rhs(True)
    press = solve_ivp(f, (touch, touch + 1e-3), xt, events=[
        event(lambda t, x: gap(x), +1),
        event(lambda t, x: cm.Rx[0] @ f(t, x), +1, terminal=False)], **opts)
    part, xp = press.t_events[0][0], press.y_events[0][0]
    (peak_time,), (xpk,) = press.t_events[1], press.y_events[1]
    return Reference(touch, part, peak_time, -keff * gap(xpk), xp[2 * m + 2:])


@pytest.fixture(scope="module")
def throw(device):
    """jaw_r held open and settled; the heavy object (linear law, no damping, no friction,
    no holder) thrown at it from the centre at THROW; with its reference impact."""
    cs = opened(device)
    cs.place(heavy())
    cs.x_obj[2] = THROW
    return cs, reference_impact(cs, 2e4)


def test_touch_and_parting_instants_match_an_independent_integration(throw):
    """The touch and the parting are located inside the steps at the reference's instants,
    to 1 ns (measured 1.6e-15 s): 1 ns before each the contact is as it was, 1 ns after it
    has switched; the object leaves with the reference's velocity."""
    cs, ref = throw
    assert 3.1e-4 < ref.touch < 3.3e-4            # 16 um at 5 cm/s
    assert 3.0e-5 < ref.part - ref.touch < 4.5e-5
    for t, before, then in ((ref.touch, "apart", "touching"), (ref.part, "touching", "apart")):
        assert states(after(cs, t - 1e-9)) == [before, "apart"]
        assert states(after(cs, t + 1e-9)) == [then, "apart"]
    gone = after(cs, ref.part + 1e-9)
    np.testing.assert_allclose(gone.contact_state().velocity, ref.velocity, rtol=1e-7,
                               atol=1e-9 * THROW)
    assert gone.contact_state().touches == 1


def test_impact_force_matches_an_independent_integration(throw):
    """The normal force at the reference's peak instant is the reference's peak force."""
    cs, ref = throw
    assert 5e-3 < ref.peak_force < 2e-2           # about 9.6 mN
    np.testing.assert_allclose(normals(after(cs, ref.peak_time))[0], ref.peak_force,
                               rtol=1e-7)


def test_impact_peak_is_the_peak_of_an_impact_inside_a_step(throw):
    """``impact_peak`` reports the peak normal force of an impact that begins and ends
    inside one 0.1 ms step."""
    cs, ref = throw
    c = copy.deepcopy(cs)
    for _ in range(4):
        c.step(1e-4)
    jaw = c.contact_state().jaws[0]
    assert jaw.state == "apart" and c.contact_state().touches == 1
    np.testing.assert_allclose(jaw.impact_peak, ref.peak_force, rtol=1e-3)


@pytest.mark.parametrize("ripple", [
    0.0,
    1e-21,
    4e-21,
    1e-18,
    1e-15,
    1e-12, 1e-9])
def test_event_search_locates_a_nearly_linear_approach(ripple):
    """A gap of 463 nm closing at 5 cm/s with a ripple at 888 Hz (a jaw at rest, or nearly):
    earliest_zero finds its zero, 9.26 us, to 1 ps. The local root written as
    (d + sqrt(d^2 + 2 M2 g)) / M2 would cancel when 2 M2 g << d^2, reporting the zero too
    early, at once, or not at all (a step the object passes into the jaw); the conjugate
    form events.py uses does not."""
    c0, c1, c2 = np.array([4.63e-7]), np.array([-THROW]), np.array([0.0])
    lam = np.array([5582.5j, -5582.5j])
    W = np.array([[-1j * ripple, 1j * ripple]])

    def g(t):
        return float(c0[0] + c1[0] * t + (W[0] @ np.exp(lam * t)).real)

    root = brentq(g, 0.0, 1e-5, xtol=1e-18)
    hit = earliest_zero(c0, c1, c2, W, lam, 1e-5)
    assert hit is not None
    assert abs(hit[0] - root) < 1e-12 and hit[1] == [0]


# ---------------------------------------------------------------------- 3. energy
def mechanical_energy(cs, qs):
    """Modes: 0.5 (v^2 + w^2 (q - q_static)^2) each (the force held, mass-normalised modes),
    plus the object's 0.5 m |r|^2 [J]; no contact energy (for the jaws apart)."""
    eng = cs.engine
    m = eng.size
    q, v = cs.sim.z[:m], cs.sim.z[m:2 * m]
    r = cs.x_obj[2:]
    return 0.5 * np.sum(v * v + (eng.omega * (q - qs)) ** 2) + 0.5 * cs.cm.mass * (r @ r)


@pytest.mark.parametrize("full, rattle", [
    (False, 1e-8), (True, 1e-8),
    (False, 0.0)])
def test_a_bounce_without_damping_keeps_the_energy(undamped, full, rattle):
    """No structural and no contact damping: a light object (1e-7 kg) thrown at jaw_r
    bounces off it, and the mechanical energy after it has separated equals the energy
    before to 1e-6 (measured 5e-15). The jaws rattle slightly (modal velocities
    ``rattle``, ~1 nm at the jaws) or are exactly at rest."""
    eng = Engine.build(undamped.model, full=True) if full else undamped.engine
    cs, qs = at_rest_open(undamped, eng, rattle)
    cs.place(heavy(mass=1e-7))
    cs.x_obj[2] = THROW
    before = mechanical_energy(cs, qs)
    for _ in range(100):
        cs.step(1e-5)
        if cs.contact_state().touches and states(cs) == ["apart", "apart"]:
            break
    st = cs.contact_state()
    assert st.touches == 1 and states(cs) == ["apart", "apart"]
    assert st.velocity[0] < -0.5 * THROW             # it came back
    assert mechanical_energy(cs, qs) == pytest.approx(before, rel=1e-6)


# ---------------------------------------------------------------------- 4. tunnelling
def fast_throw(cs):
    """The heavy object thrown at 1 m/s from the centre of the open jaws at jaw_r (16 um
    away), then 1 ms: in one step of 1 ms, and in 1000 steps of 1 us."""
    cs.place(heavy())
    cs.x_obj[2] = 1.0
    fine = copy.deepcopy(cs)
    for _ in range(1000):
        fine.step(1e-6)
    return after(cs, 1e-3), fine


def test_a_fast_object_does_not_tunnel_through_a_jaw(device):
    """At 1 m/s the object would cross the 16 um gap and the jaw in well under one 1 ms
    step: it touches, bounces between the jaws (5 touches), and ends where 1 us steps put
    it. The jaws, opened 100 ms before, still rattle by ~0.1 um (still jaws: see
    test_event_search_locates_a_nearly_linear_approach)."""
    one, fine = fast_throw(opened(device, 100))
    for cs in (one, fine):
        st = cs.contact_state()
        assert st.touches >= 2
        assert abs(st.position[0]) < 30e-6           # between the faces (16 um gaps)
        assert max(cs.penetrations()) < 20e-6         # never through a jaw
    a, b = one.contact_state(), fine.contact_state()
    assert a.touches == b.touches
    np.testing.assert_allclose(a.position[0], b.position[0], rtol=1e-7)   # measured 3e-11
    np.testing.assert_allclose(a.velocity[0], b.velocity[0], rtol=1e-7)
    np.testing.assert_allclose(normals(one), normals(fine), rtol=0,
                               atol=1e-7 * normals(fine).max())
    np.testing.assert_allclose(point(one, "C"), point(fine, "C"), rtol=1e-7)


# ---------------------------------------------------------------------- 5. exactness
def test_one_long_step_equals_ten_short_ones_in_contact(gripped):
    """Gripped, then pulled sideways by 1 mN: one 1 ms step gives the same contact forces,
    point C and object as ten 0.1 ms steps (exact pieces; Hertz: through its grid events)."""
    a = copy.deepcopy(gripped)
    a.set_pull([1e-3, 0.0])
    b = copy.deepcopy(a)
    a.step(1e-3)
    for _ in range(10):
        b.step(1e-4)
    assert states(a) == states(b) == ["touching", "touching"]
    Na, Nb = normals(a), normals(b)
    assert abs(Na[0] - Na[1]) > 0.2 * Na.mean()      # the pull moved it: a real transient
    if a.cm.obj.law == "hertz":
        assert a.events > gripped.events             # grid crossings inside the step
    np.testing.assert_allclose(Na, Nb, rtol=1e-9)
    np.testing.assert_allclose(point(a, "C"), point(b, "C"), rtol=1e-9)
    np.testing.assert_allclose(a.contact_state().position, b.contact_state().position,
                               rtol=1e-12)


# ---------------------------------------------------------------------- 6. bad objects
@pytest.mark.parametrize("fields, field", [
    ({"law": "linear", "stiffness": -1}, "stiffness"),
    ({"preset": "pebble"}, "preset"),
    ({"shape": "box", "size": [1e-4, 1e-4], "law": "hertz", "youngs_modulus": 1e9}, "law"),
    ({"preset": "bead", "size": [1e-4, 1e-4]}, "size"),      # a sphere's is its diameter
    ({"preset": "bead", "mass": 10**400}, "mass"),           # past a float's range
])
def test_bad_objects_are_refused_with_their_field(fields, field):
    """Every problem of an object is reported under its field, under 'object'."""
    with pytest.raises(InputError) as e:
        parse_object(fields)
    assert e.value.where == "object"
    assert any(p.startswith(f"{field}: ") for p in e.value.problems), e.value.problems


def test_an_overlapping_object_is_refused(device):
    """The jaws at rest (closed): a centred 0.2 mm bead would overlap each by 25 um."""
    cs = simulator(device)
    with pytest.raises(InputError) as e:
        cs.place(parse_object("bead"))
    problems = e.value.problems
    assert len(problems) == 2
    assert all(p.startswith("object.position: ") and " by 25 um " in p for p in problems)
    assert not cs.placed


def test_an_object_wider_than_the_widest_opening_is_refused(device):
    """The widest opening (the piezo at its 0.5 N limit) at the contact height is
    150 um + the two jaws' ux there, from a static solve: an object 1 % narrower fits
    (4.2 um clear of each face), one 1 % wider is refused naming object.diameter."""
    spec, model = device.spec, device.model
    f_max = model.force_limits[0, 1]
    u = np.linalg.solve(model.K, model.input_matrix[:, 0] * f_max)

    def ux(name):                                    # at the contact height
        x, y, theta = model.outputs[name] @ u
        oy = next(o.point[1] for o in spec.outputs if o.name == name)
        return x - (Y_CONTACT - oy) * theta

    widest = 150e-6 + ux("C") - ux("jaw_l")
    assert 0.8e-3 < widest < 0.9e-3
    cs, _ = at_rest_open(device, device.engine, force=f_max)
    cs.place(parse_object({"preset": "bead", "diameter": 0.99 * widest}))
    np.testing.assert_allclose(-cs.penetrations(), 0.005 * widest, rtol=1e-6)
    cs.remove()
    with pytest.raises(InputError) as e:
        cs.place(parse_object({"preset": "bead", "diameter": 1.01 * widest}))
    (msg,) = [p for p in e.value.problems if p.startswith("object.diameter: ")]
    assert f"({widest * 1e3:.4g} mm at the actuators' force limits)" in msg


# ---------------------------------------------------------------------- 7. symmetry
def test_a_centred_bead_is_gripped_symmetrically(grip_hertz):
    """The gripper and a centred bead are mirror-symmetric about x = 0: both jaws press
    equally, the bead stays at x = 0, and the jaw tips move as mirror images."""
    cs = grip_hertz
    N = normals(cs)
    assert N[0] > 1e-3
    assert abs(N[0] / N[1] - 1.0) < 1e-6             # measured 1e-16
    assert abs(cs.contact_state().position[0]) < 1e-12    # measured 4e-16 m
    C, L = point(cs, "C"), point(cs, "jaw_l")
    np.testing.assert_allclose(L, C * [-1, 1, -1], rtol=1e-6)


# ---------------------------------------------------------------------- friction
def test_a_damped_touch_starts_with_no_tangential_force(device):
    """A frictional, damped object thrown at jaw_r: 1 ns after the touch its normal force
    is the damper's (a jump, c x 5 cm/s in series with the residual flexibility) but the
    stick spring has just been anchored: no tangential force yet (|T| < 1e-3 N; measured
    T = -1.8 mN at N = 42 mN with the reduced engine, 3.5e-8 N with every mode kept)."""
    cs = opened(device)
    cs.place(heavy(damping=1.0, friction=0.4))
    cs.x_obj[2] = THROW
    gap = -cs.contact_state().jaws[0].penetration  # the jaws are still to ~1e-12 m
    c = after(cs, gap / THROW + 1e-9)
    jaw = c.contact_state().jaws[0]
    assert jaw.state == "sticking"
    assert 0.3 * 1.0 * THROW < jaw.normal < 1.0 * THROW
    assert abs(jaw.tangential) < 1e-3 * jaw.normal


def test_hertz_impact_matches_a_fine_reference_with_the_true_law(device):
    """The bead's Hertz law (E* of glass on aluminium) on a 1e-5 kg object thrown at jaw_r:
    against DOP853 on the true law N = 4/3 E* sqrt(R) (delta - D N)^1.5 (solved with the
    loads' residual flexibility D at every evaluation), the piecewise-linear interpolant
    gives the contact's duration, its peak force and the exit velocity to 0.1 % (its force
    is at most 0.023 % off the law)."""
    cs = opened(device)
    cs.place(parse_object({"preset": "bead", "mass": 1e-5, "damping": 0.0, "friction": 0.0,
                           "holder": None}))
    cs.x_obj[2] = THROW
    cm, law = cs.cm, cs.cm.laws[0]
    m = cm.m
    x0 = np.concatenate([cs.sim.z[:2 * m], cs.x_obj])
    u = np.zeros(cm.nu)
    u[:cm.na] = cs.sim.command
    u[cm.one] = 1.0
    D = cm.Dl[0, 0]
    c = 4.0 / 3.0 * law.modulus * np.sqrt(law.radius)

    def gap(x, j=0):
        return cm.gap0[j] + cm.Rx[2 * j] @ x + cm.Ru[2 * j] @ u

    def normal(x):
        d0 = -gap(x)
        if d0 <= 0:
            return 0.0
        N = c * d0 ** 1.5
        for _ in range(60):                      # N = c (d0 - D N)^1.5, Newton
            d = max(d0 - D * N, 0.0)
            r = N - c * d ** 1.5
            N -= r / (1.0 + 1.5 * c * D * np.sqrt(d))
        return N

    def f(t, x):
        lam = np.zeros(2 * cm.J)
        lam[0] = normal(x)
        return cm.A0 @ x + cm.B0 @ u + cm.Bl @ lam

    def ev(fun, direction):
        fun.direction, fun.terminal = direction, True
        return fun

    scale = np.concatenate([np.full(m, 1e-7), np.full(m, 1e-3), [1e-5, 1e-5, 0.05, 0.05]])
    opts = dict(method="DOP853", rtol=1e-11, atol=1e-12 * scale)
    fl = solve_ivp(f, (0.0, 1e-3), x0, events=[ev(lambda t, x: gap(x), -1)], **opts)
    touch, xt = fl.t_events[0][0], fl.y_events[0][0]
    pr = solve_ivp(f, (touch, touch + 1e-3), xt, events=[ev(lambda t, x: gap(x), +1)],
                   dense_output=True, **opts)
    part, xp = pr.t_events[0][0], pr.y_events[0][0]
    ts = np.linspace(touch, part, 2001)
    peak = max(normal(pr.sol(t)) for t in ts)
    # the simulator: fine steps around the impact to read its force and its parting
    sim = after(cs, touch - 1e-7)
    forces, t, t_part = [], touch - 1e-7, None
    while t < part + 5e-6:
        sim.step(2e-7)
        t += 2e-7
        forces.append(normals(sim)[0])
        if t_part is None and t > touch + 1e-6 and states(sim)[0] == "apart":
            t_part = t
    assert t_part is not None
    lo, hi = t_part - 4e-7, t_part                 # the parting to 1e-11 s: one step each
    while hi - lo > 1e-11:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if states(after(cs, mid))[0] != "apart" else (lo, mid)
    np.testing.assert_allclose(max(forces), peak, rtol=1e-3)
    np.testing.assert_allclose(hi - touch, part - touch, rtol=1e-3)
    np.testing.assert_allclose(sim.contact_state().velocity[0], xp[2 * m + 2], rtol=1e-3)
