"""Rewrite the build machine's paths baked into the ROS wheels' CMake exports.

The rosidl export files of the PyPI wheels name /opt/python/cp311-cp311/... include
directories that exist only on the machine that built the wheels; configuring a message
package then fails with "Imported target ... includes non-existent path". Replace them with
this interpreter's include directory and numpy's. Idempotent: a second run changes nothing.

usage: python fix_ros_cmake_paths.py PREFIX   (PREFIX: the venv holding share/<pkg>/cmake)
"""
import os
import sys
import sysconfig

import numpy

OLD_PYTHON_INCLUDE = '/opt/python/cp311-cp311/include/python3.11'
OLD_NUMPY_INCLUDE = '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include'


def main(argv):
    prefix = argv[1] if len(argv) > 1 else sys.prefix
    replacements = [
        # numpy's path first: it starts with the same /opt/python/cp311-cp311 root
        (OLD_NUMPY_INCLUDE, numpy.get_include()),
        (OLD_PYTHON_INCLUDE, sysconfig.get_paths()['include']),
    ]
    for _, new in replacements:
        if not os.path.isdir(new):
            sys.exit(f'fix_ros_cmake_paths: {new} does not exist; install the Python headers '
                     f'(Debian/Ubuntu: apt-get install python3.11-dev)')
    changed = 0
    for root, _, files in os.walk(os.path.join(prefix, 'share')):
        for name in files:
            if not name.endswith('.cmake'):
                continue
            path = os.path.join(root, name)
            with open(path, encoding='utf-8', errors='surrogateescape') as f:
                text = f.read()
            if '/opt/python/cp311-cp311' not in text:
                continue
            new_text = text
            for old, new in replacements:
                new_text = new_text.replace(old, new)
            if new_text != text:
                with open(path, 'w', encoding='utf-8', errors='surrogateescape') as f:
                    f.write(new_text)
                changed += 1
    if changed:
        print(f'fix_ros_cmake_paths: rewrote {changed} CMake file(s) under {prefix}/share')


if __name__ == '__main__':
    main(sys.argv)
