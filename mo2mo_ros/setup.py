from glob import glob

from setuptools import find_packages, setup

package_name = 'mo2mo_ros'

# One line per executable: `ros2 run mo2mo_ros <name>` on a ROS 2 install,
# `.venv/lib/mo2mo_ros/<name>` (and `.venv/bin/<name>`) in the embedded environment.
executables = {
    'sim_robot': 'mo2mo_ros.nodes.sim_robot:main',
    'recorder': 'mo2mo_ros.nodes.recorder:main',
    'bag_recover': 'mo2mo_ros.tools.bag_recover:main',
    'bilateral_controller': 'mo2mo_ros.nodes.bilateral_controller:main',
    'operator': 'mo2mo_ros.nodes.operator:main',
    'motion_copy_system': 'mo2mo_ros.nodes.motion_copy_system:main',
    'robot_loop': 'mo2mo_ros.nodes.robot_loop:main',
    'translator': 'mo2mo_ros.nodes.translator:main',
    'live_view': 'mo2mo_ros.nodes.live_view:main',
    'train': 'mo2mo_ros.tools.train:main',
    'evaluate': 'mo2mo_ros.tools.evaluate:main',
    'demo': 'mo2mo_ros.tools.demo:main',
    'characters': 'mo2mo_ros.tools.characters:main',
    'transfer': 'mo2mo_ros.tools.transfer:main',
    'check_driver': 'mo2mo_ros.tools.check_driver:main',
    'generate_urdf': 'mo2mo_ros.tools.generate_urdf:main',
    # the command line of the whole graph: mo2mo up | status | write | ... (mo2mo_ros/cli)
    'mo2mo': 'mo2mo_ros.cli.main:main',
}

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={package_name: ['models/*.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
    ],
    install_requires=['setuptools'],
    # colcon test runs pytest only for a package that declares it (colcon-core's pytest step reads
    # tests_require or the 'test' extra); without it colcon test ran 0 tests and passed
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='mo2mo_ros maintainers',
    maintainer_email='maintainers@mo2mo-ros.org',
    description='Non-expert to expert motion translation on a ROS 2 motion-copying system.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in executables.items()],
    },
)
