"""The position servos of the hand, read from the one hand description (MJCF)."""

import numpy as np

from cosam_core.exceptions import InvalidInputError
from cosam_core.hand_model import HandModel


def servo_gains(hand: HandModel) -> np.ndarray:
    """K_p of each joint's position servo [N·m/rad], joint order of `hand`, from the MJCF.

    Each joint is driven by the position actuator of the same name.
    """
    import mujoco  # here: only the node that needs the gains pays its import (about 0.2 s)

    model = mujoco.MjModel.from_xml_path(str(hand.mjcf_path))
    gains = []
    for name in hand.joint_names:
        try:
            actuator = model.actuator(name)
        except KeyError as error:
            raise InvalidInputError(
                f'no actuator for joint {name!r} in {hand.mjcf_path}', name
            ) from error
        gains.append(float(actuator.gainprm[0]))
    gains = np.array(gains)
    if np.any(gains <= 0.0):
        raise InvalidInputError('servo gains must be positive', gains)
    return gains
