from glob import glob

from setuptools import find_packages, setup

package_name = 'hrp2_suspension'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['models/*.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')),
        ('share/' + package_name + '/config/robots', glob('config/robots/*.yaml')),
        ('share/' + package_name + '/config/sros2', glob('config/sros2/*.xml')),
        ('share/' + package_name + '/config/foxglove', glob('config/foxglove/*.json')),
        ('share/' + package_name + '/config/rviz', glob('config/rviz/*.rviz')),
        ('share/' + package_name + '/models', glob('hrp2_suspension/models/*.xml')),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='hrp2_suspension developers',
    maintainer_email='dev@example.com',
    description='HRP-2 suspension simulation, control loop and ROS 2 interface.',
    license='BSD-3-Clause',
    python_requires='>=3.11',
    entry_points={
        'console_scripts': [
            'hrp2-suspension = hrp2_suspension.cli:main',
            'mujoco_bridge = hrp2_suspension.nodes.mujoco_bridge:main',
            'pattern_generator = hrp2_suspension.nodes.pattern_generator:main',
            'motion_suspension = hrp2_suspension.nodes.motion_suspension:main',
            'stabilizer = hrp2_suspension.nodes.stabilizer:main',
            'joint_servo = hrp2_suspension.nodes.joint_servo:main',
        ],
    },
)
