"""What the plotting scripts share: a figure saved, or one line saying why it could not be.

A file that cannot be written (a full disk, a read-only folder) ends the script with
"cannot write FILE: REASON" on stderr and exit status 1, not a traceback: axisbench shows that
line in its note that the figures were skipped.
"""

import os
import sys


def save(fig, path, dpi=110):
    """Writes `fig` to `path` and closes it; exits with one line if the file cannot be written."""
    import matplotlib.pyplot as plt

    try:
        fig.savefig(path, dpi=dpi)
    except OSError as e:
        try:
            os.remove(path)  # a PNG cut short is no figure
        except OSError:
            pass
        sys.exit(f"cannot write {path}: {e.strerror or e}")
    finally:
        plt.close(fig)


def run(main):
    """Runs `main`; any other file error ends the script with one line naming the file."""
    try:
        main()
    except OSError as e:
        sys.exit(f"{e.filename or 'file error'}: {e.strerror or e}")
