"""The graph's Fast DDS participant profile (cosam_ros/config/fastdds_profiles.xml): the
environment names it, Fast DDS reads it without an XML error, and it holds the announcement
period alone. That Fast DDS then announces every 0.5 s is not checked here: its effect on
start-up is measured (docs/benchmarks.md, "Start-up: discovery")."""

import os
from pathlib import Path
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from rosutil import REPO, isolated_env, next_domain_id

pytestmark = pytest.mark.ros

PROFILE = REPO / 'ros_ws' / 'src' / 'cosam_ros' / 'config' / 'fastdds_profiles.xml'
INSTALLED = REPO / 'ros_ws' / 'install' / 'cosam_ros' / 'share' / 'cosam_ros' / 'config'
VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
FAST_DDS_ANNOUNCEMENT_PERIOD = 3.0  # [s] Fast DDS's default leaseAnnouncement
NAMESPACE = {'dds': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
XML_ERROR = 'XMLPARSER'  # the category of Fast DDS's errors on a profile it cannot read
# A node comes up on the environment's profile: Fast DDS reports a profile it cannot read on
# stderr and goes on with its defaults.
NODE = (
    'import rclpy; rclpy.init(); n = rclpy.create_node("profile_probe"); '
    'n.destroy_node(); rclpy.shutdown()'
)


def exported_profile(**environment: str) -> str:
    """FASTRTPS_DEFAULT_PROFILES_FILE after sourcing scripts/env.sh in `environment`."""
    env = {k: v for k, v in os.environ.items() if k != VARIABLE}
    env.update(environment)
    result = subprocess.run(
        ['bash', '-c', f'source {REPO / "scripts" / "env.sh"} && printf %s "${VARIABLE}"'],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return result.stdout


def node_output(profile: Path) -> str:
    """stdout and stderr of a process that creates a node with `profile` as Fast DDS's."""
    env = isolated_env(next_domain_id(), **{VARIABLE: str(profile)})
    result = subprocess.run(
        [sys.executable, '-c', NODE], env=env, capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    return result.stdout + result.stderr


def seconds(duration: ET.Element) -> float:
    return float(duration.findtext('dds:sec', '0', NAMESPACE)) + 1e-9 * float(
        duration.findtext('dds:nanosec', '0', NAMESPACE)
    )


def test_the_environment_names_the_installed_profile_unless_another_one_is_set():
    assert exported_profile() == str(INSTALLED / PROFILE.name)
    assert (INSTALLED / PROFILE.name).read_bytes() == PROFILE.read_bytes()
    assert exported_profile(**{VARIABLE: '/elsewhere/profiles.xml'}) == '/elsewhere/profiles.xml'
    other_checkout = '/old/ros_ws/install/cosam_ros/share/cosam_ros/config/' + PROFILE.name
    assert exported_profile(**{VARIABLE: other_checkout}) == str(INSTALLED / PROFILE.name)


def test_the_default_participant_profile_shortens_the_announcement_period_alone():
    root = ET.parse(PROFILE).getroot()
    (profiles,) = root
    assert profiles.tag == f'{{{NAMESPACE["dds"]}}}profiles'
    (participant,) = profiles
    assert participant.tag == f'{{{NAMESPACE["dds"]}}}participant'
    assert participant.get('is_default_profile') == 'true'
    # Transports, the discovery range and the lease stay Fast DDS's and ROS's.
    (rtps,) = participant
    (builtin,) = rtps
    (discovery,) = builtin
    (announcement,) = discovery
    assert announcement.tag == f'{{{NAMESPACE["dds"]}}}leaseAnnouncement'
    assert 0.0 < seconds(announcement) < FAST_DDS_ANNOUNCEMENT_PERIOD


def test_fast_dds_reads_the_profile_and_reports_one_it_cannot(tmp_path):
    assert XML_ERROR not in node_output(PROFILE)
    broken = tmp_path / 'broken.xml'
    broken.write_text(PROFILE.read_text().replace('</leaseAnnouncement>', ''))
    output = node_output(broken)
    assert XML_ERROR in output and str(broken) in output
