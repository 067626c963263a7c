"""Node parameters: one declaration serves the rclpy nodes and the standalone runner.

Each :class:`Param` has a default, a description with its unit, and a range or a set of
choices. The rclpy adapters declare them with ParameterDescriptors (ranges included, so
``ros2 param set`` refuses bad values); the standalone runner validates the same table. The
files in ``config/*.yaml`` use the ROS layout: ``/**/NODE_NAME: {ros__parameters: {...}}``
(the node in any namespace; ``/**`` for every node, or a fully qualified name).
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass

from ..errors import InputError, Problems
from ..validate import read_yaml, shown

__all__ = ["Param", "SIM_PARAMS", "CONTROLLER_PARAMS", "RECORDER_PARAMS", "validate", "defaults",
           "load_param_file", "IDEAL_SIM", "IDEAL_CONTROLLER", "check_controller_mechanism"]

#: the overrides that make every model of the device ideal, and the controller take the
#: measurement as it is: the exact device (flexgripper run --ideal)
IDEAL_SIM = {"sensors": "ideal", "actuators": "ideal"}
IDEAL_CONTROLLER = {"estimator": "none", "hysteresis_compensation": "none"}


#: what YAML 1.1 (PyYAML) leaves a string and YAML 1.2 (ROS's parser) reads as a number
_YAML11_FLOAT = re.compile(r"[-+]?[0-9]+(\.[0-9]*)?[eE][-+]?[0-9]+")


@dataclass(frozen=True)
class Param:
    name: str
    default: object
    description: str              # what it is, with its unit
    low: float | None = None      # inclusive range for numbers
    high: float | None = None
    choices: tuple | None = None
    read_only: bool = False       # needs a restart (the rclpy adapter refuses to change it)
    parse: object = None          # f(value): reads the value itself, raising InputError

    @property
    def kind(self) -> type:
        return type(self.default)

    def check(self, value, p: Problems) -> object:
        k = self.kind
        if k is float and isinstance(value, int) and not isinstance(value, bool):
            if abs(value) > sys.float_info.max:
                p.add(self.name, "must be finite, got an integer past a float's range")
                return value
            value = float(value)
        if k is float and isinstance(value, str) and _YAML11_FLOAT.fullmatch(value.strip()):
            value = float(value)            # YAML 1.1 reads 6e2 as a string (ROS: a double)
        if k is list:
            if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
                p.add(self.name, f"must be a list of strings, got {shown(value)}")
            return list(value) if isinstance(value, (list, tuple)) else value
        if not isinstance(value, k) or (k is int and isinstance(value, bool)):
            p.add(self.name, f"must be {k.__name__}, got {shown(value)}")
            return value
        if k is float and not math.isfinite(value):
            p.add(self.name, f"must be finite, got {shown(value)}")
        elif self.low is not None and value < self.low or self.high is not None and value > self.high:
            p.add(self.name, f"must be in [{self.low:g}, {self.high:g}], got {shown(value)}")
        elif self.choices is not None and value not in self.choices:
            p.add(self.name, f"must be one of {', '.join(map(str, self.choices))}, got "
                             f"{shown(value)}")
        return value


SIM_PARAMS = (
    Param("mechanism", "", "mechanism YAML file; empty: the installed config/gripper.yaml",
          read_only=True),
    Param("publish_rate", 1000.0, "rate of joint_states and point_c, and of the simulation "
                                  "steps [Hz]", 1.0, 20000.0),
    Param("marker_rate", 20.0, "rate of the markers (deformed mechanism) [Hz]; 0: none",
          0.0, 100.0),
    Param("diagnostics_rate", 1.0, "rate of the diagnostics [Hz]", 0.1, 10.0),
    Param("marker_exaggeration", 50.0, "scale of the displacements in the markers [-]",
          1.0, 1e5),
    Param("real_time_factor", 1.0, "simulated seconds per wall-clock second; != 1 publishes "
                                   "/clock with the simulated time [-]", 0.01, 1000.0,
          read_only=True),
    Param("step_mode", "elapsed", "how the device advances: elapsed (each publish tick by "
                                  "the time since the last one times real_time_factor: the "
                                  "device keeps to the clock however late a tick comes), "
                                  "fixed (exactly 1/publish_rate per tick: samples exactly "
                                  "periodic in simulated time, a command acts from the tick "
                                  "before its arrival; own clock on /clock) or lockstep (one "
                                  "period only once the command answering the last sample "
                                  "has arrived -- a joint_command stamped with that sample, "
                                  "or any force_command after it -- or lockstep_timeout has "
                                  "passed: a loop over topics equal to the in-process loop on "
                                  "any machine; own clock on /clock, every other node "
                                  "use_sim_time)",
          choices=("elapsed", "fixed", "lockstep"), read_only=True),
    Param("lockstep_timeout", 1.0, "lockstep: wall-clock time to wait for the command that "
                                   "answers a sample before stepping with the held command "
                                   "and counting a late command [s]", 1e-4, 3600.0),
    Param("realtime_priority", 0, "elapsed and fixed modes under ROS: 1..99 runs the tick "
                                  "thread SCHED_FIFO at this priority (Linux: root, "
                                  "CAP_SYS_NICE or an rtprio limit); 0: normal scheduling",
          0, 99, read_only=True),
    Param("max_frequency", 20000.0, "modes up to this frequency are integrated, the others "
                                    "enter through the static correction [Hz]", 1.0, 1e9,
          read_only=True),
    Param("full_model", False, "integrate every mode (slower, no static correction needed)",
          read_only=True),
    Param("frame_id", "gripper_base", "frame of point_c and the markers", read_only=True),
    Param("sensors", "modelled", "modelled: point_c_measured and strain read through the "
                                 "sensor models of the mechanism file (sensors:, or the "
                                 "defaults: a capacitive sensor at C, 0.16 nm/sqrt(Hz), "
                                 "5 kHz, 16 bits); ideal: they read the truth, to the bit",
          choices=("modelled", "ideal"), read_only=True),
    Param("actuators", "modelled", "modelled: each command goes through the force driver "
                                   "of the mechanism file (driver:, or the default 16-bit "
                                   "DAC with no latency or lag) and a piezo stack's "
                                   "hysteresis and creep; ideal: held as it comes, to the bit",
          choices=("modelled", "ideal"), read_only=True),
    Param("noise_seed", 0, "seed of the sensors' noise (a recording stores it: the same seed "
                           "gives the same noise) and of the floor's vibration [-]",
          0, 2**31 - 1, read_only=True),
    Param("floor", "none", "the base's vibration: none, a vibration criterion (VC-A .. VC-E, "
                           "office, workshop: on its curve in every one-third octave 1-80 "
                           "Hz, both axes), or a CSV file of t [s], ax, ay [m/s^2]",
          read_only=True),
    Param("temperature_step", 0.0, "a thermal drift: the piece's temperature moves by this "
                                   "much toward a new value [K] (0: none)", -50.0, 50.0,
          read_only=True),
    Param("temperature_time_constant", 600.0, "how fast it gets there (first order) [s]",
          1e-3, 1e6, read_only=True),
    Param("object", "bead", "the object ~/place_object puts between the jaws: a preset "
                            "(bead: 0.2 mm glass bead; cell: soft 0.2 mm cell) or its fields "
                            "as a YAML mapping, e.g. {preset: bead, friction: 0.2}",
          parse=lambda v: _contact().parse_object_text(v, "object")),
    Param("object_position", "", "where ~/place_object puts the object's centre, '[x, y]' "
                                 "[m]; empty: the middle of the jaws' gap",
          parse=lambda v: _contact().parse_position_text(v, "object_position")),
)

CONTROLLER_PARAMS = (
    Param("tf_file", "", "identified transfer function (YAML); empty: the installed "
                         "config/identified_tf.yaml", read_only=True),
    Param("mechanism", "", "mechanism YAML (rest position of point C, force limits, yield "
                           "force); empty: the installed config/gripper.yaml", read_only=True),
    Param("control_rate", 1000.0, "rate of the control law and of force_command [Hz]",
          10.0, 20000.0, read_only=True),
    Param("command_topic", "force_command", "where the force goes: force_command "
                                            "(std_msgs/Float64MultiArray) or joint_command "
                                            "(sensor_msgs/JointState, stamped with the point_c "
                                            "sample it answers: the lockstep device's and "
                                            "ros2_control's topic convention); a device of "
                                            "piezo stacks takes voltage_command [V]",
          choices=("force_command", "joint_command", "voltage_command"), read_only=True),
    Param("hysteresis_compensation", "inverse", "a piezo stack's hysteresis: inverse (the "
                                                "command passes the inverse of the stack's "
                                                "Prandtl-Ishlinskii model from the "
                                                "mechanism file) or none (the loop's "
                                                "feedback alone)",
          choices=("inverse", "none"), read_only=True),
    Param("trigger", "point_c", "what runs a control step: point_c (each sample the device "
                                "publishes, so the loop runs in step with the device, which "
                                "must publish at control_rate) or timer (the node's own timer "
                                "at control_rate, sampling the latest point_c)",
          choices=("point_c", "timer"), read_only=True),
    Param("feedback", "point_c_measured", "the topic the loop is closed on: "
                                          "point_c_measured (what the device's sensor "
                                          "reads) or point_c (the ground truth)",
          choices=("point_c_measured", "point_c"), read_only=True),
    Param("estimator", "none", "none: the law takes the measurement itself; kalman: a "
                               "steady-state Kalman filter's estimate of point C (the "
                               "identified model with a force disturbance, and the sensor's "
                               "noise): ten times finer at rest on the identified device, "
                               "slower and less damped on one unlike the model",
          choices=("none", "kalman"), read_only=True),
    Param("measurement_noise", 0.0, "estimator: RMS of a reading at rest [m]; 0: the "
                                    "mechanism file's displacement sensor's (noise over its "
                                    "bandwidth, and the ADC)", 0.0, 1e-3, read_only=True),
    Param("estimator_disturbance", 1e-5, "estimator: intensity of the force disturbance it "
                                         "allows for [N/sqrt(s)]: larger follows a device "
                                         "unlike the model sooner, smaller filters more",
          1e-9, 10.0, read_only=True),
    Param("settling_time", 0.01, "2 % settling time the nominal step response is designed "
                                 "for [s]", 0.001, 1.0, read_only=True),
    Param("reference_time", 0.0, "duration of the shaped setpoint move [s]; 0: 80 % of "
                                 "settling_time", 0.0, 1.0, read_only=True),
    Param("feedforward_gain", 1.0, "scale of the inverse-static-gain feedforward [-]; < 1 "
                                   "trades nominal speed for robustness to a softer device",
          0.0, 1.5, read_only=True),
    Param("loop_delay", 0.0, "robust design: the longest delay [s] from a sample to its "
                             "command acting on the device that the feedback stays stable "
                             "for (a transport's: ROS in real time); 0: none, the sampled "
                             "loop of lockstep and the in-process run", 0.0, 0.1,
          read_only=True),
    Param("design", "robust", "robust (shaping, feedforward, robust feedback) or pid (the "
                              "plain baseline)", choices=("robust", "pid"), read_only=True),
    Param("yield_fraction", 0.8, "setpoints needing more than this fraction of the yield "
                                 "force at rest are refused [-]", 0.05, 1.0),
    Param("initial_setpoint", 0.0, "setpoint before the first message on setpoint [m]",
          -1e-3, 1e-3, read_only=True),
    Param("diagnostics_rate", 1.0, "rate of the diagnostics [Hz]", 0.1, 10.0),
    Param("approach_speed", 3e-4, "grasp: how fast the gap closes until contact [m/s]",
          1e-6, 1.0),
    Param("force_rise_time", 0.01, "grasp: the grip force's reference rises to the goal's "
                                    "over this time after contact [s]", 0.0, 1.0),
)

RECORDER_PARAMS = (
    Param("bag", "", "bag folder to write; empty: flexgripper_YYYYmmdd_HHMMSS in the "
                     "working directory", read_only=True),
    Param("topics", ["force_command", "joint_command", "voltage_command", "joint_states",
                     "point_c",
                     "point_c_measured", "strain", "markers", "diagnostics", "setpoint",
                     "device_description"],
          "topics to record, relative to the node's namespace (absolute names allowed)",
          read_only=True),
    Param("compression", "zstd", "chunk compression", choices=("zstd", "lz4", "none"),
          read_only=True),
    Param("chunk_size", 1048576, "bytes per MCAP chunk (a killed recorder loses at most "
                                 "one chunk)", 4096, 1 << 28, read_only=True),
)


def _contact():
    from ..contact import objects        # (numpy and the contact law: when needed only)

    return objects


def defaults(decls) -> dict:
    return {d.name: d.default for d in decls}


def validate(values: dict, decls, where: str | None = None) -> dict:
    """Defaults overridden by ``values``; unknown names and bad values are named."""
    p = Problems(where)
    by_name = {d.name: d for d in decls}
    out = defaults(decls)
    for k, v in values.items():
        if k == "use_sim_time":          # declared by every ROS node; meaningless here
            continue
        if k not in by_name:
            p.add(k, f"is not a parameter (parameters: {', '.join(by_name)})")
            continue
        before = len(p.items)
        out[k] = by_name[k].check(v, p)
        if by_name[k].parse is not None and len(p.items) == before:
            _parse(by_name[k], out[k], p)
    p.raise_if_any()
    return out


def _parse(decl: Param, value, p: Problems) -> None:
    """``decl.parse(value)``, its problems added under the parameter's name: a value that
    is read only when it is used (the object, at ~/place_object) is checked when given."""
    try:
        decl.parse(value)
    except InputError as exc:
        for item in exc.problems:
            p.add(exc.where or decl.name, item)


def load_param_file(path, node_name: str) -> dict:
    """The ``ros__parameters`` of ``node_name`` (or of ``/**``) in a ROS parameter file."""
    path = str(path)
    data, _ = read_yaml(path)
    if not isinstance(data, dict):
        raise InputError(["must map node names to {ros__parameters: ...}"], where=path)
    out, found = {}, False
    for key in ("/**", f"/**/{node_name}", node_name, f"/{node_name}",
                f"/gripper/{node_name}"):
        block = data.get(key)
        if block is None:
            continue
        if not isinstance(block, dict) or not isinstance(block.get("ros__parameters"), dict):
            raise InputError([f"{key}: must hold a mapping 'ros__parameters'"], where=path)
        out.update(block["ros__parameters"])
        found = True
    if not found and data:
        keys = ", ".join(map(str, list(data)[:6]))
        raise InputError([f"holds no parameters for node {node_name} (expected "
                          f"'/**/{node_name}: {{ros__parameters: ...}}'); its keys are "
                          f"{keys}: is it the right file (a mechanism file?)"], where=path)
    return out


def check_controller_mechanism(controller: dict, device_mechanism,
                               where: str = "controller parameters") -> None:
    """Refuse a controller parameter ``mechanism`` that names another file than the device's
    (``device_mechanism``): the ROS controller node loads it, but a run on one bus designs
    the controller on the device's own mechanism, so another file would be ignored."""
    from pathlib import Path

    from ..paths import resolve_mechanism

    given = controller.get("mechanism") or ""
    if not given:
        return
    try:
        mine = Path(resolve_mechanism(given)).resolve()
    except InputError as exc:
        raise InputError([f"mechanism: {exc.where}: {item}" for item in exc.problems],
                         where=where) from None
    device = Path(resolve_mechanism(device_mechanism or "gripper")).resolve()
    if mine != device:
        raise InputError([f"mechanism: {shown(given)} is not the device's mechanism "
                          f"({device}); the controller is designed on the device's (the "
                          f"option --mechanism, or the sim parameter mechanism): leave it "
                          f"empty or name the same file"], where=where)
