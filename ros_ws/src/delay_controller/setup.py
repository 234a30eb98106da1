from glob import glob

from setuptools import find_packages, setup

package_name = 'delay_controller'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools', 'numpy', 'delay_plant'],
    zip_safe=True,
    maintainer='delay-loop team',
    maintainer_email='delay-loop@example.invalid',
    description='Control laws for delayed measurements and the controller node.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'controller_node = delay_controller.controller_node:main',
        ],
    },
)
