"""Scenarios of the run script: which nodes to start, their parameters, and the goal to send.

A scenario is a YAML file in `scripts/scenarios/` (or any path):

    description: one line
    nodes:                       # started in this order, stopped in reverse
      simulator: {clock_mode: lockstep}      # name: parameter overrides (or empty)
      planner:
    goal:                        # optional: sent through /cosam/manipulate once ready
      position: [0.0, 0.0, 0.1]  # [m]
      rpy: [0.0, 0.0, 0.0]       # [rad], roll-pitch-yaw (R = Rz(y) Ry(p) Rx(r))
      relative: true             # position/rpy relative to the object pose seen at ready
      duration: 10.0             # [s]; 0 lets the planner choose
      frame: world
      expect: [SUCCEEDED]        # result codes that count as the expected outcome
    duration: 20.0               # optional: stop after this many simulated seconds
    model:                       # optional: values of the shared model (cosam_core.model)
      object: {radius: 0.03, mass: 0.05, friction: 0.6}   # [m], [kg], [-]
      grasp: {min_normal_force: 0.5}                        # [N]

Node names are the fixed names of the graph (NODES); a node of another package can be given
as `name: {package: pkg, module: mod, config: path/to.yaml, parameters: {...}}`.

The object and the grasp limits are not node parameters: every node reads them from one model
file (its `model_file` parameter), which the run script writes from the model (default
cosam_description's, or `--model FILE`) with the scenario's `model:` values
(`Scenario.build_model`) and hands to every node it starts (`Scenario.model_file`).
"""

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Optional

import yaml

from cosam_core.exceptions import InvalidInputError
from cosam_core.model import Model, load_model
from cosam_msgs.action import Manipulate
from cosam_ros.model import MODEL_FILE_PARAMETER

from .graph import CliError

REPO = Path(__file__).resolve().parents[2]
SCENARIO_DIR = REPO / 'scripts' / 'scenarios'
SOURCE_DIR = REPO / 'ros_ws' / 'src'
DEFAULT_SCENARIO = 'paper_s5'

RESULT_CODES = {
    'SUCCEEDED': Manipulate.Result.SUCCEEDED,
    'INVALID_GOAL': Manipulate.Result.INVALID_GOAL,
    'UNREACHABLE': Manipulate.Result.UNREACHABLE,
    'ABORTED': Manipulate.Result.ABORTED,
    'CANCELED': Manipulate.Result.CANCELED,
}
RESULT_NAMES = {code: name for name, code in RESULT_CODES.items()}
MODEL_FILE = MODEL_FILE_PARAMETER.name  # the node parameter the run script sets
# Parameters the nodes no longer have: their values are the shared model's (`model:`).
MODEL_VALUES = (
    'ball_radius',
    'ball_mass',
    'object_radius',
    'object_mass',
    'friction',
    'min_normal_force',
    'max_normal_force',
    'effort_margin',
    'effort_fraction',
    'friction_use_limit',
)


@dataclass(frozen=True)
class NodeKind:
    """Where a node of the graph lives and what it must offer (paper figure 5)."""

    package: str
    module: str
    publishes: tuple = ()  # topics it must publish before the graph is up
    subscribes: tuple = ()  # topics it must subscribe to (matched to a started provider)
    action_server: str = ''  # action it must serve

    @property
    def config(self) -> Path:
        """The node's parameter file: ros_ws/src/<package>/config/<node>.yaml, else the
        package's shared one (cosam_controller/config/controller.yaml)."""
        name = self.module.removesuffix('_node')
        directory = SOURCE_DIR / self.package / 'config'
        shared = directory / f'{self.package.removeprefix("cosam_")}.yaml'
        own = directory / f'{name}.yaml'
        return own if own.exists() or not shared.exists() else shared


_SENSORS = ('/hand/contacts', '/hand/joint_states')
NODES = {
    'simulator': NodeKind(
        'cosam_sim',
        'simulator_node',
        publishes=('/clock', '/hand/joint_states', '/hand/contacts', '/object/pose'),
        subscribes=('/hand/joint_commands',),
    ),
    'planner': NodeKind(
        'cosam_planner',
        'planner_node',
        publishes=('/cosam/path',),
        action_server='/cosam/manipulate',
    ),
    'object_motion_generator': NodeKind(
        'cosam_controller',
        'object_motion_generator',
        publishes=('/cosam/object_twist',),
        subscribes=('/object/pose', '/cosam/path'),
    ),
    'contact_motion_generator': NodeKind(
        'cosam_controller',
        'contact_motion_generator',
        publishes=('/cosam/contact_velocities',),
        subscribes=(*_SENSORS, '/cosam/path'),
    ),
    'grasp_force_optimizer': NodeKind(
        'cosam_controller',
        'grasp_force_optimizer',
        publishes=('/cosam/grasp_forces',),
        subscribes=(*_SENSORS, '/cosam/path'),
    ),
    'compliant_motion_control': NodeKind(
        'cosam_controller',
        'compliant_motion_control',
        publishes=('/hand/joint_commands', '/cosam/status'),
        subscribes=(
            *_SENSORS,
            '/cosam/object_twist',
            '/cosam/contact_velocities',
            '/cosam/grasp_forces',
        ),
    ),
    'scene': NodeKind('cosam_viz', 'scene_node', publishes=('/cosam/scene',)),
}
# The controllers' object pose source, and what the run script derives from it.
POSE_SOURCE = 'object_pose_source'
COMMANDS_NEED_CAMERA = 'commands_need_camera'
VIEWER = 'scene'  # the scene node, started with a simulator unless --no-viz
CONTROLLER_NODES = (
    'object_motion_generator',
    'contact_motion_generator',
    'grasp_force_optimizer',
    'compliant_motion_control',
)
# `--composed`: the four controller nodes in one process (cosam_controller.composed).
COMPOSED_PROCESS = 'controller'
COMPOSED_MODULE = 'composed'


@dataclass
class NodeSpec:
    """One node to start: name, how, with which parameter file and overrides."""

    name: str
    kind: NodeKind
    config: Path
    parameters: dict = field(default_factory=dict)

    def command(self, python: str, model_file: Optional[Path] = None) -> list:
        """`python -m pkg.module --ros-args --params-file CONFIG -p node:name:=value ...`,
        and `-p node:model_file:=MODEL_FILE` when `model_file` is given.

        Overrides name the node: rcl ranks a node's own section of a parameter file above a
        plain `-p name:=value`, so only `-p node:name:=value` overrides what the file sets.
        """
        args = [
            python,
            '-m',
            f'{self.kind.package}.{self.kind.module}',
            '--ros-args',
            '-r',
            f'__node:={self.name}',
            '--params-file',
            str(self.config),
        ]
        return args + self.parameter_args(model_file)

    def value(self, name: str) -> object:
        """The node's parameter `name` as it will start: the override, else its parameter
        file's (the node's own section above the `/**` one), else None."""
        if name in self.parameters:
            return self.parameters[name]
        try:
            sections = yaml.safe_load(self.config.read_text()) or {}
        except (OSError, yaml.YAMLError) as error:
            raise CliError(f'{self.config}: {error}') from None
        for section in (self.name, f'/{self.name}', '/**'):
            values = (sections.get(section) or {}).get('ros__parameters') or {}
            if name in values:
                return values[name]
        return None

    def parameter_args(self, model_file: Optional[Path] = None) -> list:
        """`-p node:name:=value` of each override, then of `model_file` if given."""
        args = []
        for name, value in self.parameters.items():
            args += ['-p', f'{self.name}:{name}:={parameter_text(value)}']
        if model_file is not None:
            args += ['-p', f'{self.name}:{MODEL_FILE}:={model_file}']
        return args


@dataclass
class Goal:
    """The Manipulate goal of a scenario."""

    position: tuple  # [m]
    rpy: tuple = (0.0, 0.0, 0.0)  # [rad]
    relative: bool = False
    duration: float = 0.0  # [s]
    frame: str = 'world'
    expect: tuple = ('SUCCEEDED',)


@dataclass
class Scenario:
    """A parsed, checked scenario file."""

    name: str
    path: Path
    description: str
    nodes: list
    goal: Optional[Goal] = None
    duration: Optional[float] = None  # [s] simulated
    composed: bool = False  # the controller nodes in one process (compose())
    model: Optional[dict] = None  # the `model:` section: overrides of the model's values
    model_file: Optional[Path] = None  # set by the run script: every node's `model_file`

    def node(self, name: str) -> Optional[NodeSpec]:
        return next((n for n in self.nodes if n.name == name), None)

    def build_model(self, base: Optional[Path] = None) -> Model:
        """The run's model: the model file `base` (None: cosam_description's) with the
        scenario's `model:` values; InvalidInputError (cosam_core.model's) when bad."""
        if self.model is not None and not isinstance(self.model, dict):
            raise InvalidInputError(
                f'scenario {self.path.name}: model must be a mapping of '
                f'sections (object, grasp), got {self.model!r}',
                self.model,
            )
        model = load_model(base)
        try:
            return model.with_overrides(self.model or {})
        except InvalidInputError as error:
            raise InvalidInputError(f'scenario {self.path.name}: {error}', error.value) from None

    def match_pose_sources(self) -> None:
        """One object pose source for the run, the controller nodes' `object_pose_source`: the
        planner takes the same (the estimate it plans from is the controllers'
        /object/pose_estimate), and the simulator's `commands_need_camera` follows it (on the
        camera alone a controller sends no command for a sample whose frame was lost, so the
        lockstep simulator must not wait for one; on the estimate every sample gets its
        command). CliError when the four disagree, or when the scenario sets the planner's or
        the simulator's against them."""
        sources = {n.value(POSE_SOURCE) for n in self.nodes if n.name in CONTROLLER_NODES}
        if not sources:
            return
        if len(sources) > 1:
            raise CliError(
                f'scenario {self.name}: the controller nodes must share one {POSE_SOURCE}, '
                f'got {", ".join(sorted(map(str, sources)))}'
            )
        (source,) = sources
        derived = {'planner': (POSE_SOURCE, source)}
        derived['simulator'] = (COMMANDS_NEED_CAMERA, source == 'camera')
        for name, (parameter, value) in derived.items():
            spec = self.node(name)
            if spec is None:
                continue
            given = spec.parameters.get(parameter)
            if given is not None and given != value:
                raise CliError(
                    f"scenario {self.name}: {name} {parameter} is set from the controllers' "
                    f'{POSE_SOURCE} ({source}); leave it out'
                )
            spec.parameters[parameter] = value

    def set_viewer(self, on: bool) -> None:
        """Start the scene node (VIEWER, with its own parameter file and simulated time) when
        `on` and the scenario starts a simulator; leave it out when not `on`."""
        present = self.node(VIEWER)
        if not on:
            if present is not None:
                self.nodes.remove(present)
        elif present is None and self.node('simulator') is not None:
            kind = NODES[VIEWER]
            self.nodes.append(NodeSpec(VIEWER, kind, kind.config, {'use_sim_time': True}))

    def process_of(self, name: str) -> str:
        """The name of the process that runs node `name` (its own name unless composed)."""
        return COMPOSED_PROCESS if self.composed and name in CONTROLLER_NODES else name

    def compose(self) -> None:
        """Run the four controller nodes in one process, intra-process (see
        cosam_controller.composed); CliError unless the scenario has all four, each the
        graph's own node with the same parameter file."""
        specs = [n for n in self.nodes if n.name in CONTROLLER_NODES]
        if len(specs) != len(CONTROLLER_NODES):
            raise CliError(
                f'--composed: scenario {self.name} must start all four controller '
                f'nodes ({", ".join(CONTROLLER_NODES)})'
            )
        for spec in specs:
            if (
                spec.kind.package != NODES[spec.name].package
                or spec.kind.module != NODES[spec.name].module
                or spec.config != specs[0].config
            ):
                raise CliError(
                    f'--composed: node {spec.name} is not one of the graph nodes '
                    'with the shared parameter file; it cannot be composed'
                )
        sim_times = {repr(s.parameters.get('use_sim_time')) for s in specs}
        if len(sim_times) > 1:  # the composed nodes share one clock (share_time_source)
            raise CliError(
                '--composed: the controller nodes must agree on use_sim_time '
                f'(got {", ".join(sorted(sim_times))})'
            )
        self.composed = True

    def processes(self, python: str) -> list:
        """`[(process name, command)]` to start, in order; the composed controller takes the
        place of its first node."""
        out = []
        for spec in self.nodes:
            if not self.composed or spec.name not in CONTROLLER_NODES:
                out.append((spec.name, spec.command(python, self.model_file)))
            elif not any(name == COMPOSED_PROCESS for name, _ in out):
                out.append((COMPOSED_PROCESS, self.composed_command(python)))
        return out

    def composed_command(self, python: str) -> list:
        """`python -m cosam_controller.composed --ros-args --params-file CONFIG -p
        node:name:=value ...` (each override, and each node's `model_file`, names its node, as
        in NodeSpec.command)."""
        specs = [n for n in self.nodes if n.name in CONTROLLER_NODES]
        args = [
            python,
            '-m',
            f'{specs[0].kind.package}.{COMPOSED_MODULE}',
            '--ros-args',
            '--params-file',
            str(specs[0].config),
        ]
        for spec in specs:
            args += spec.parameter_args(self.model_file)
        return args


def parameter_text(value: object) -> str:
    """A parameter value as `-p name:=VALUE` text (YAML, as rcl parses it)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(parameter_text(v) for v in value) + ']'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def available_scenarios() -> list:
    """Names of the scenarios in scripts/scenarios/."""
    return sorted(p.stem for p in SCENARIO_DIR.glob('*.yaml'))


def scenario_path(name: str) -> Path:
    """The file of scenario `name` (a name in scripts/scenarios/ or a path to a YAML file)."""
    path = Path(name)
    if path.suffix in ('.yaml', '.yml') and path.exists():
        return path
    candidate = SCENARIO_DIR / f'{name}.yaml'
    if candidate.exists():
        return candidate
    raise CliError(f'unknown scenario {name!r} (available: {", ".join(available_scenarios())})')


def finite_list(value: object, length: int, what: str) -> tuple:
    """`value` as a tuple of `length` finite floats; CliError naming `what` otherwise."""
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise CliError(f'{what} must be a list of {length} numbers, got {value!r}')
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise CliError(f'{what} must hold finite numbers, got {value!r}')
        out.append(float(v))
    return tuple(out)


def _parse_goal(data: object, where: str) -> Goal:
    if not isinstance(data, dict):
        raise CliError(f'{where}: goal must be a mapping')
    unknown = set(data) - {'position', 'rpy', 'relative', 'duration', 'frame', 'expect'}
    if unknown:
        raise CliError(f'{where}: goal has unknown keys {sorted(unknown)}')
    duration = data.get('duration', 0.0)
    if (
        isinstance(duration, bool)
        or not isinstance(duration, (int, float))
        or not math.isfinite(duration)
        or duration < 0
    ):
        raise CliError(f'{where}: goal duration must be a number >= 0 [s], got {duration!r}')
    expect = data.get('expect', ['SUCCEEDED'])
    expect = [expect] if isinstance(expect, str) else expect
    if not isinstance(expect, list) or not expect or any(e not in RESULT_CODES for e in expect):
        raise CliError(
            f'{where}: goal expect must list result codes of '
            f'{sorted(RESULT_CODES)}, got {expect!r}'
        )
    return Goal(
        position=finite_list(data.get('position'), 3, f'{where}: goal position'),
        rpy=finite_list(data.get('rpy', [0.0, 0.0, 0.0]), 3, f'{where}: goal rpy'),
        relative=bool(data.get('relative', False)),
        duration=float(duration),
        frame=str(data.get('frame', 'world')),
        expect=tuple(expect),
    )


def _parse_node(name: str, data: object, where: str) -> NodeSpec:
    data = {} if data is None else data
    if not isinstance(data, dict):
        raise CliError(f'{where}: node {name}: expected a mapping of parameters')
    custom = {k: data[k] for k in ('package', 'module', 'config', 'parameters') if k in data}
    if custom:
        if set(data) - set(custom):
            raise CliError(
                f'{where}: node {name}: with package/module, parameters go under "parameters:"'
            )
        base = NODES.get(name)
        package = custom.get('package', base.package if base else None)
        module = custom.get('module', base.module if base else None)
        if not package or not module:
            raise CliError(
                f'{where}: node {name} is not a node of the graph '
                f'({", ".join(NODES)}); give its package and module'
            )
        kind = NodeKind(
            package,
            module,
            *((base.publishes, base.subscribes, base.action_server) if base else ()),
        )
        config = Path(custom['config']) if 'config' in custom else kind.config
        if not config.is_absolute():
            config = REPO / config
        parameters = custom.get('parameters') or {}
    else:
        if name not in NODES:
            raise CliError(f'{where}: unknown node {name!r} (nodes: {", ".join(NODES)})')
        kind, config, parameters = NODES[name], NODES[name].config, data
    if not isinstance(parameters, dict):
        raise CliError(f'{where}: node {name}: parameters must be a mapping')
    for key, value in parameters.items():
        if key == MODEL_FILE:
            raise CliError(
                f'{where}: node {name}: the run script sets {MODEL_FILE} (for every '
                'node alike); give model values in the model: section of the scenario'
            )
        if key in MODEL_VALUES and kind == NODES.get(name):  # a graph node
            raise CliError(
                f'{where}: node {name}: parameter {key} is a value of the shared '
                'model: set it in the model: section of the scenario (object: '
                'radius, mass, friction; grasp: the force limits)'
            )
        values = value if isinstance(value, list) else [value]
        if any(isinstance(v, (dict, list)) or v is None for v in values) or any(
            isinstance(v, float) and not math.isfinite(v) for v in values
        ):
            raise CliError(
                f'{where}: node {name}: parameter {key} = {value!r} is not a '
                'finite number, bool, string or list of them'
            )
    return NodeSpec(name, kind, config, dict(parameters))


def load_scenario(name: str) -> Scenario:
    """Read and check scenario `name` (see the module docstring); CliError when malformed."""
    path = scenario_path(name)
    where = f'scenario {path.name}'
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise CliError(f'{where}: cannot read: {str(exc).splitlines()[0]}') from None
    if not isinstance(data, dict) or not isinstance(data.get('nodes'), dict) or not data['nodes']:
        raise CliError(f'{where}: needs a "nodes:" mapping of the nodes to start')
    unknown = set(data) - {'description', 'nodes', 'goal', 'duration', 'model'}
    if unknown:
        raise CliError(f'{where}: unknown keys {sorted(unknown)}')
    nodes = [_parse_node(str(n), d, where) for n, d in data['nodes'].items()]
    goal = _parse_goal(data['goal'], where) if data.get('goal') is not None else None
    duration = data.get('duration')
    if duration is not None and (
        isinstance(duration, bool)
        or not isinstance(duration, (int, float))
        or not math.isfinite(duration)
        or duration <= 0
    ):
        raise CliError(f'{where}: duration must be a positive number [s], got {duration!r}')
    return Scenario(
        path.stem,
        path,
        str(data.get('description', '')),
        nodes,
        goal,
        None if duration is None else float(duration),
        model=data.get('model'),
    )
