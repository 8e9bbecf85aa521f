import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'mill_bringup'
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
    description='Bring-up: the shipped scenarios and part programs, and the millctl executable.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'millctl = mill_bringup.executables:millctl',
            'recorder = mill_bringup.executables:recorder',
            'manager = mill_bringup.executables:manager',
            'path_viewer = mill_bringup.executables:path_viewer',
        ],
    },
)
