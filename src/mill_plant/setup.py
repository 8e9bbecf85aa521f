import glob

from setuptools import find_packages, setup

PACKAGE = 'mill_plant'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob.glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='mill motion maintainers',
    maintainer_email='maintainers@mill-motion.org',
    description='Machine model, simulated plant (exact ZOH), disturbances and encoders; plant simulator and hardware driver nodes.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant_sim = mill_plant.plant_sim_node:main',
            'axis_driver = mill_plant.axis_driver_node:main',
        ],
    },
)
