import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'mill_plant'
# Every file under the package's data directories ships under share/<package>/, so files
# added later follow: config/ (machine models, controllers, weights), scenarios/, parts/.
SHIPPED = [(os.path.join('share', PACKAGE, os.path.dirname(f)), [f])
           for d in ('config', 'scenarios', 'parts')
           for f in sorted(glob.glob(d + '/**/*', recursive=True)) if os.path.isfile(f)]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ] + SHIPPED,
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
            'daq_emulator = mill_plant.daq_emulator:main',
        ],
    },
)
