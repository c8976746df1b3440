from glob import glob

from setuptools import find_packages, setup

package_name = 'cosam_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='CoSAM2 developers',
    maintainer_email='cosam2@example.org',
    description='ROS adapters shared by the CoSAM2 nodes.',
    license='Apache-2.0',
)
