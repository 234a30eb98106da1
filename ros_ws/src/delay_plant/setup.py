from glob import glob

from setuptools import find_packages, setup

package_name = 'delay_plant'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],

    install_requires=['setuptools', 'numpy'],
    zip_safe=True,
    maintainer='delay-loop team',
    maintainer_email='delay-loop@example.invalid',
    description='Robot plant models (2-DOF arm, DC-motor joints) and the plant node.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'plant_node = delay_plant.plant_node:main',
        ],
    },
)
