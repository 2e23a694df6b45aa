"""``python -m compare``: the same entry as the ``compare`` command.

ImageMagick installs a program called ``compare`` too; when it comes first on
PATH, this form always reaches roverbench.
"""

from compare.cli.entry import main

main(prog_name="compare")
