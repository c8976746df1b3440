from glob import glob

from setuptools import find_packages, setup

package_name = 'cosam_controller'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='CoSAM2 developers',
    maintainer_email='cosam2@example.org',
    description='The CoSAM2 controller, one node per block of the paper.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'object_motion_generator = cosam_controller.object_motion_generator:main',
            'contact_motion_generator = cosam_controller.contact_motion_generator:main',
            'grasp_force_optimizer = cosam_controller.grasp_force_optimizer:main',
            'compliant_motion_control = cosam_controller.compliant_motion_control:main',
            'controller = cosam_controller.composed:main',
        ],
    },
)
