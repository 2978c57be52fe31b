from glob import glob

from setuptools import find_packages, setup

package_name = 'cambada_motion'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['cambada_motion', 'cambada_motion.*', 'msg_defs']),
    package_data={'cambada_motion': ['fastdds_discovery.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.dbc')),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
        ('share/' + package_name + '/rviz', glob('rviz/*.rviz')),
    ],
    install_requires=['setuptools', 'numpy', 'python-can', 'cantools'],
    extras_require={'test': ['pytest', 'hypothesis']},
    zip_safe=True,
    maintainer='cambada_motion developers',
    maintainer_email='cambada-motion@example.com',
    description='Predictive control for omni-directional robots (CAMBADA) on ROS 2',
    license='Apache-2.0',
    entry_points={
        # the fault-injection test double, as a python-can interface (can.Bus(interface=...))
        'can.interface': [
            'fault_injection = cambada_motion.can.faultbus:FaultInjectionBus',
        ],
        'console_scripts': [
            'agent = cambada_motion.nodes.agent:main',
            'hwcomm = cambada_motion.nodes.hwcomm:main',
            'fake_odometry = cambada_motion.nodes.fake_odometry:main',
            'demo = cambada_motion.tools.demo:main',
            'experiment = cambada_motion.tools.experiment.cli:main',
            'analyze = cambada_motion.analysis.cli:main',
            'estimate_delay = cambada_motion.analysis.delay_cli:main',
            'fault_drill = cambada_motion.tools.drills.cli:main',
            'benchmark = cambada_motion.tools.benchmark.cli:main',
        ],
    },
)
