"""ros2 launch cambada_motion cambada_motion.launch.py [namespace:=/robot1] [sim:=true]
   [params_file:=a.yaml[,b.yaml...]] [can_interface:=socketcan] [can_channel:=can0]
   [frame_prefix:=robot1/] [namespaced_tf:=false] [rviz:=false] [use_sim_time:=false]

Starts agent and hwcomm (and, with sim:=true, fake_odometry in place of the robot) with
the package's config/cambada_motion.yaml, then each file of ``params_file`` (a comma-separated
list; later files win). The same executables and parameters as the runner of this
repository (cambada_motion.tools.harness.launcher), for a full ROS 2 install.

The CAN bus: with sim:=true the simulated robot's ``virtual`` bus; with sim:=false
``socketcan`` on ``can0`` unless ``can_interface``/``can_channel`` say otherwise (they go
to hwcomm last, so they win over every params file).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = 'cambada_motion'


def _nodes(context):
    def arg(name):
        return LaunchConfiguration(name).perform(context)

    def flag(name):
        return arg(name).lower() in ('true', '1', 'yes')

    share = get_package_share_directory(PACKAGE)
    params = [os.path.join(share, 'config', 'cambada_motion.yaml')]
    params += [p.strip() for p in arg('params_file').split(',') if p.strip()]
    sim = flag('sim')
    common = {'use_sim_time': flag('use_sim_time')}
    if arg('frame_prefix'):
        common['frame_prefix'] = arg('frame_prefix')
    bus = {}
    if arg('can_interface') or not sim:
        bus['can_interface'] = arg('can_interface') or 'socketcan'
    if arg('can_channel') or not sim:
        bus['can_channel'] = arg('can_channel') or 'can0'
    namespace = arg('namespace')
    # namespaced_tf: this robot's TF tree in its namespace (tf, tf_static), as Nav2's
    # multi-robot bringup; msg_defs.NAMESPACED_TF_REMAPS says the same for the runner
    remaps = [('/tf', 'tf'), ('/tf_static', 'tf_static')] if flag('namespaced_tf') else []

    def node(name, extra=None, required=True):
        # agent and hwcomm are required: one that exits (a bad params file: status 2 and
        # a FATAL line) ends the launch, rather than leaving the rest running
        return Node(package=PACKAGE, executable=name, name=name, namespace=namespace,
                    output='screen', emulate_tty=True, remappings=remaps,
                    parameters=[*params, common, *([extra] if extra else [])],
                    on_exit=Shutdown(reason=f'{name} exited') if required else None)
    nodes = [node('agent'), node('hwcomm', bus)]
    if sim:
        nodes.append(node('fake_odometry', required=False))
    if flag('rviz'):
        nodes.append(Node(package='rviz2', executable='rviz2', name='rviz2', output='screen',
                          arguments=['-d', os.path.join(share, 'rviz', 'cambada_motion.rviz')],
                          parameters=[{'use_sim_time': common['use_sim_time']}]))
    return nodes


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='Robot namespace, e.g. /robot2'),
        DeclareLaunchArgument('params_file', default_value='',
                              description='Extra parameter files after the package config, '
                              'comma-separated (later ones win), e.g. the robot\'s own'),
        DeclareLaunchArgument('sim', default_value='true',
                              description='Start fake_odometry (no robot) on a virtual bus'),
        DeclareLaunchArgument('can_interface', default_value='',
                              description='python-can interface of hwcomm ("" = virtual '
                              'with sim:=true, socketcan without)'),
        DeclareLaunchArgument('can_channel', default_value='',
                              description='CAN channel ("" = the virtual one with sim:=true, '
                              'can0 without)'),
        DeclareLaunchArgument('frame_prefix', default_value='',
                              description='Prefix of the TF frames ("" = from the namespace)'),
        DeclareLaunchArgument('namespaced_tf', default_value='false',
                              description='true: /tf and /tf_static in the namespace (a TF '
                              'tree per robot, as Nav2 multi-robot); false: one shared tree'),
        DeclareLaunchArgument('rviz', default_value='false',
                              description='Also start RViz with rviz/cambada_motion.rviz'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='Follow /clock'),
        OpaqueFunction(function=_nodes),
    ])
