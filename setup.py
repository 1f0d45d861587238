import sys
from glob import glob

from setuptools import find_packages, setup

package_name = 'stableinv_ros'

# colcon runs `setup.py install`/`develop`, which put the console scripts in
# lib/stableinv_ros (setup.cfg) for `ros2 run`; bin/stableinv puts the CLI on PATH
# after `source install/setup.bash`. pip (wheels) puts console scripts in bin/ itself.
on_path = ([('bin', ['scripts/stableinv'])]
           if {'install', 'develop'} & set(sys.argv[1:]) else [])

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'benchmarks']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
    ] + on_path,
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='stableinv_ros developers',
    maintainer_email='stableinv-ros@example.org',
    description='Stable inversion (servo constraints, Simpson BVP) for flexible '
                'non-minimum-phase manipulators, with ROS 2 solver, plant and player nodes.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'stableinv = stableinv_ros.cli:main',
            'solver_node = stableinv_ros.nodes.entry:solver_node',
            'plant_node = stableinv_ros.nodes.entry:plant_node',
            'player_node = stableinv_ros.nodes.entry:player_node',
            'recorder_node = stableinv_ros.nodes.entry:recorder_node',
        ],
    },
)
