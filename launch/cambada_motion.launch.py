"""ros2 launch cambada_motion cambada_motion.launch.py [namespace:=/robot1] [sim:=true]
   [params_file:=...] [use_sim_time:=false]

Starts agent and hwcomm (and, with sim:=true, fake_odometry in place of the robot) with
the package's config/cambada_motion.yaml. The same executables and parameters as the
runner of this repository (cambada_motion.sim.launcher), for a full ROS 2 install.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default_params = os.path.join(get_package_share_directory('cambada_motion'), 'config',
                                  'cambada_motion.yaml')
    namespace = LaunchConfiguration('namespace')
    params = LaunchConfiguration('params_file')
    use_sim_time = LaunchConfiguration('use_sim_time')
    common = dict(package='cambada_motion', namespace=namespace, output='screen',
                  emulate_tty=True,
                  parameters=[params, {'use_sim_time': use_sim_time}])
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='Robot namespace, e.g. /robot2'),
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='Parameters YAML of the three nodes'),
        DeclareLaunchArgument('sim', default_value='true',
                              description='Start fake_odometry (no robot)'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='Follow /clock'),
        # Fast DDS over UDP on loopback, no shared memory, unless the user chose otherwise:
        # with shared memory a crashed node can stall the others' publishing for a second.
        SetEnvironmentVariable('FASTDDS_BUILTIN_TRANSPORTS',
                               EnvironmentVariable('FASTDDS_BUILTIN_TRANSPORTS',
                                                   default_value='UDPv4')),
        Node(executable='agent', name='agent', **common),
        Node(executable='hwcomm', name='hwcomm', **common),
        Node(executable='fake_odometry', name='fake_odometry',
             condition=IfCondition(LaunchConfiguration('sim')), **common),
    ])
