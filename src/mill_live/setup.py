import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'mill_live'
# The Foxglove layouts ship under share/<package>/layouts/.
SHIPPED = [(os.path.join('share', PACKAGE, os.path.dirname(f)), [f])
           for f in sorted(glob.glob('layouts/**/*', recursive=True)) if os.path.isfile(f)]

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
    description='A live view of a run in Foxglove: the contract topics and the planned path over the Foxglove WebSocket protocol.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'live = mill_live.live_node:main',
        ],
    },
)
