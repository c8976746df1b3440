"""How far the DDS discovery of the `cosam` tools reaches: this machine unless asked.

ROS 2 Jazzy reads the range from ROS_AUTOMATIC_DISCOVERY_RANGE (its own default is SUBNET:
any host that multicast reaches) and extra unicast peers from ROS_STATIC_PEERS
(`'10.0.0.2;10.0.0.3'`). `cosam` sets the range in its own environment before a sub-command
runs, so every node the run script starts inherits it: the option `--discovery` if given,
else the environment's ROS_AUTOMATIC_DISCOVERY_RANGE, else LOCALHOST. ROS_STATIC_PEERS is
left as the environment has it.
"""

from collections.abc import MutableMapping
import socket
from typing import Optional

RANGE_VARIABLE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
OPTION = '--discovery'
CHOICES = {'localhost': 'LOCALHOST', 'subnet': 'SUBNET'}
DEFAULT_RANGE = 'LOCALHOST'
HELP = (
    f'{OPTION} {{{",".join(CHOICES)}}}: DDS discovery range of this command and of the '
    'nodes it starts, accepted anywhere on the command line (default: '
    f'{RANGE_VARIABLE} from the environment, else localhost: this machine only); subnet: '
    'also every host that multicast reaches. Unicast peers: ROS_STATIC_PEERS '
    '(e.g. "10.0.0.2;10.0.0.3").'
)


# RTPS default ports (Fast DDS's): participant 0's unicast discovery port of domain d.
PORT_BASE, DOMAIN_GAIN, FIRST_UNICAST_OFFSET = 7400, 250, 10
DOMAIN_IDS = range(1, 102)  # valid ROS domain ids with the default ports (0 left to users)


def domain_in_use(domain: int) -> bool:
    """Whether a DDS participant on this host holds `domain` (its first participant's
    discovery port, 7410 + 250 d, is bound): another graph runs there."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(('', PORT_BASE + DOMAIN_GAIN * domain + FIRST_UNICAST_OFFSET))
        except OSError:
            return True
    return False


class DiscoveryOptionError(ValueError):
    """A malformed --discovery option (the message is one line)."""


def pop_option(argv: list) -> tuple:
    """`(choice, rest)`: the value of the last `--discovery X` or `--discovery=X` in `argv`
    (None if there is none) and `argv` without those options. Arguments after a `--` are
    left alone. DiscoveryOptionError if a value is missing or not one of CHOICES."""
    choice, rest = None, []
    args = iter(argv)
    for arg in args:
        if arg == '--':
            rest.append(arg)
            rest.extend(args)
            break
        if arg == OPTION:
            value = next(args, None)
            if value is None:
                raise DiscoveryOptionError(f'{OPTION} needs a value: {" or ".join(CHOICES)}')
        elif arg.startswith(OPTION + '='):
            value = arg[len(OPTION) + 1 :]
        else:
            rest.append(arg)
            continue
        if value not in CHOICES:
            raise DiscoveryOptionError(f'{OPTION} must be {" or ".join(CHOICES)}, got {value!r}')
        choice = value
    return choice, rest


def discovery_range(choice: Optional[str], environ: MutableMapping) -> str:
    """The range a command runs with: `choice` (a key of CHOICES) if given, else the
    environment's (non-empty) ROS_AUTOMATIC_DISCOVERY_RANGE, else DEFAULT_RANGE. An empty
    variable counts as unset: rcl would read it as its own default, SUBNET."""
    if choice is not None:
        return CHOICES[choice]
    return environ.get(RANGE_VARIABLE) or DEFAULT_RANGE


def apply(choice: Optional[str], environ: MutableMapping) -> str:
    """Set ROS_AUTOMATIC_DISCOVERY_RANGE in `environ` (os.environ: before rclpy starts, and
    inherited by child processes) as `discovery_range` says; returns the range."""
    value = discovery_range(choice, environ)
    environ[RANGE_VARIABLE] = value
    return value
