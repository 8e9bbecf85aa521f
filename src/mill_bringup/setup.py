import glob

from setuptools import find_packages, setup

PACKAGE = 'mill_bringup'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/scenarios', glob.glob('scenarios/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='mill motion maintainers',
    maintainer_email='maintainers@mill-motion.org',
    description='millctl: scenarios, offline simulator, graph runner, recorder, bag analysis and reports.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'millctl = mill_bringup.cli:main',
            'recorder = mill_bringup.recorder_node:main',
        ],
    },
)
