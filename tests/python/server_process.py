"""A server binary as a child process on 127.0.0.1 with a free port, for the end-to-end Python tests.

The binaries print "<name> listening on port N" once they serve; Server waits for that line, keeps the
whole log for failure messages, and stop() expects a clean exit on SIGTERM.
"""

import queue
import re
import subprocess
import threading

STARTUP_TIMEOUT_S = 20


class TestFailure(Exception):
    pass


def check(cond, msg):
    if not cond:
        raise TestFailure(msg)


class Server:
    def __init__(self, name, cmd, env=None):
        self.name = name
        self.log = []
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env,
                                     text=True, bufsize=1)
        lines = queue.Queue()

        def pump():
            for line in self.proc.stdout:
                self.log.append(line.rstrip("\n"))
                lines.put(line)
            lines.put(None)

        self.reader = threading.Thread(target=pump, daemon=True)
        self.reader.start()
        self.port = None
        try:
            while self.port is None:
                line = lines.get(timeout=STARTUP_TIMEOUT_S)
                if line is None:
                    raise TestFailure("%s exited before listening (rc %s): %s"
                                      % (name, self.proc.wait(), "\n".join(self.log)))
                m = re.search(re.escape(name) + r" listening on port (\d+)", line)
                if m:
                    self.port = int(m.group(1))
        except queue.Empty:
            self.proc.kill()
            raise TestFailure("%s printed no port line within %d s: %s"
                              % (name, STARTUP_TIMEOUT_S, "\n".join(self.log))) from None
        check(self.port > 0, "%s reported port %d" % (name, self.port))
        self.address = "127.0.0.1:%d" % self.port

    def stop(self):
        """SIGTERM, then expect a clean exit (status 0) within 10 s."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                rc = self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                raise TestFailure("%s did not stop within 10 s of SIGTERM" % self.name)
        else:
            rc = self.proc.returncode
            raise TestFailure("%s died during the test (rc %s): %s" % (self.name, rc, "\n".join(self.log)))
        self.reader.join(timeout=5)
        check(rc == 0, "%s exited with status %s after SIGTERM: %s" % (self.name, rc, "\n".join(self.log)))

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
