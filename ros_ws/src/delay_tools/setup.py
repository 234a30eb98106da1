from glob import glob

from setuptools import find_packages, setup

package_name = 'delay_tools'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('delay_tools/config/*.yaml')),
    ],
    package_data={package_name: ['config/*.yaml']},
    install_requires=['setuptools', 'numpy', 'scipy', 'pyyaml', 'mcap', 'rosbags', 'matplotlib',
                      'cvxpy', 'clarabel', 'scs', 'delay_plant', 'delay_controller'],
    zip_safe=True,
    maintainer='delay-loop team',
    maintainer_email='delay-loop@example.invalid',
    description='Delay relay, bag recorder, offline simulator, analysis and LMI tools.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'relay_node = delay_tools.relay_node:main',
            'recorder_node = delay_tools.recorder_node:main',
            'delay_tools = delay_tools.cli.main:main',
        ],
    },
)
