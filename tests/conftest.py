"""Test-session set-up shared by every tier: DDS isolation before any rclpy import."""

import os

# Every test that starts nodes talks only on this machine and on its own domain, so tests
# never cross-talk with each other, a running demo, or another machine.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(20 + os.getpid() % 70))
