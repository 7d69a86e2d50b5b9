"""The rest of a child process's piped output, once a test has read some of it line by line.

``Popen.communicate(timeout=…)`` reads the pipe's file descriptor directly and so misses what
iterating ``process.stdout`` has already pulled into the text buffer: on a loaded machine the
line after the one a test waited for often sits there, and was lost (an error message a test
then did not find).
"""

from __future__ import annotations

import subprocess
import threading


def rest_of_output(process: subprocess.Popen, timeout_s: float) -> str:
    """Everything ``process`` writes to its ``stdout`` pipe from here until it exits, including
    what the text buffer already holds. Raises ``subprocess.TimeoutExpired`` if it has not exited
    within ``timeout_s``; reading goes on in the background (the pipe never fills)."""
    chunks: list[str] = []
    reader = threading.Thread(target=lambda: chunks.append(process.stdout.read()), daemon=True)
    reader.start()
    process.wait(timeout=timeout_s)
    reader.join(timeout=5.0)
    return ''.join(chunks)
