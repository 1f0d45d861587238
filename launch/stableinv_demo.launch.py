"""Launch the solver, plant, player and recorder (a real ROS 2 install with ros2launch).

    ros2 launch stableinv_ros stableinv_demo.launch.py model:=ancf output:=out/run.mcap
    ros2 service call /solver_node/compute std_srvs/srv/Trigger
    ros2 service call /player_node/start std_srvs/srv/Trigger

Export ROS_AUTOMATIC_DISCOVERY_RANGE / ROS_DOMAIN_ID yourself as your site requires;
the nodes do not force a discovery range. ``python -m stableinv_ros.pipeline`` does
the same run without ros2launch and stops everything at the end.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    config = os.path.join(get_package_share_directory('stableinv_ros'), 'config')
    model = LaunchConfiguration('model')
    output = LaunchConfiguration('output')
    return LaunchDescription([
        DeclareLaunchArgument('model', default_value='ancf',
                              description="'two_arm' or 'ancf' (solver and plant)"),
        DeclareLaunchArgument('output', default_value='out/run.mcap',
                              description='MCAP file of the recorder'),
        Node(package='stableinv_ros', executable='recorder_node', name='recorder_node',
             parameters=[os.path.join(config, 'recorder_node.yaml'), {'output': output}]),
        Node(package='stableinv_ros', executable='plant_node', name='plant_node',
             parameters=[os.path.join(config, 'plant_node.yaml'), {'model': model}]),
        Node(package='stableinv_ros', executable='player_node', name='player_node',
             parameters=[os.path.join(config, 'player_node.yaml'), {'min_subscribers': 2}],
             remappings=[('/player_node/feedforward', '/solver_node/feedforward')]),
        Node(package='stableinv_ros', executable='solver_node', name='solver_node',
             parameters=[os.path.join(config, 'solver_node.yaml'), {'model': model}]),
    ])
