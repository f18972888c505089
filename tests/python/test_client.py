"""The Python client against a real coordinator and worker: its numbers are the CLI's,
and the coordinator's reflection lets a generic client list and call the API.

    TELLS_BUILD=build python3 -m unittest discover -s tests/python
"""

import json
import os
import subprocess
import sys
import tempfile
import time
import unittest

BUILD = os.path.abspath(os.environ.get("TELLS_BUILD", "build"))
sys.path[:0] = [os.path.join(BUILD, "python", "site"), os.path.join(BUILD, "tests", "python")]

import grpc  # noqa: E402
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory  # noqa: E402

from tells_client import Client, TellsError  # noqa: E402
from tells_client import client as client_module  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))


class Stack:
    """A coordinator and one worker on loopback, in a temporary directory."""

    def __init__(self):
        self.dir = tempfile.mkdtemp(prefix="tells-python-")
        port_file = os.path.join(self.dir, "port")
        self.procs = [self._start("coordinator", [os.path.join(BUILD, "server", "tells-coordinator"), "--listen",
                                                  "127.0.0.1:0", "--port-file", port_file, "--db",
                                                  os.path.join(self.dir, "tells.db")])]
        self.address = "127.0.0.1:" + self._await_port(port_file)
        self.procs.append(self._start("worker", [os.path.join(BUILD, "worker", "tells-worker"), "--coordinator",
                                                 self.address, "--slots", "2", "--spool",
                                                 os.path.join(self.dir, "spool")]))

    @staticmethod
    def _await_port(path):
        for _ in range(200):
            if os.path.exists(path):
                with open(path) as f:
                    port = f.read().strip()
                if port:
                    return port
            time.sleep(0.05)
        raise RuntimeError("the coordinator did not say its port")

    def _start(self, name, argv):
        with open(os.path.join(self.dir, name + ".log"), "w") as log:
            return subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT)

    def cli(self, *args):
        out = subprocess.run([os.path.join(BUILD, "client", "tells"), "--coordinator", self.address, *args],
                             capture_output=True, text=True, check=True)
        return out.stdout

    def stop(self):
        for p in reversed(self.procs):
            p.terminate()
            p.wait(10)


def reflection_stubs():
    from reflection_pb2 import ServerReflectionRequest
    from reflection_pb2_grpc import ServerReflectionStub
    return ServerReflectionRequest, ServerReflectionStub


class ClientTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.stack = Stack()
        cls.client = Client(cls.stack.address)
        made = cls.client.submit(os.path.join(HERE, "small.yaml"))
        cls.sweep = made[0]["id"]
        states = [s["state"] for s in cls.client.watch(cls.sweep, interval_ms=200)]
        assert states[-1] == "done", states

    @classmethod
    def tearDownClass(cls):
        cls.client.close()
        cls.stack.stop()

    def setUp(self):
        self.pandas = client_module.pandas
        client_module.pandas = None  # plain dicts, unless a test asks for pandas

    def tearDown(self):
        client_module.pandas = self.pandas

    def cli_json(self, *args):
        return json.loads(self.stack.cli(*args, "--format", "json"))

    def test_sweeps_and_workers(self):
        sweeps = self.client.sweeps()
        self.assertEqual([s["name"] for s in sweeps], ["py-small"])
        self.assertEqual(sweeps[0]["state"], "done")
        self.assertEqual(sweeps[0]["counts"]["total"], 12)  # 4 Alices, 4 Bobs, 4 observers
        self.assertEqual(self.client.status("py-small")["id"], self.sweep)
        workers = self.client.workers()
        self.assertEqual(len(workers), 1)
        self.assertEqual(workers[0]["completed"], 12)

    def test_every_jobs_metrics_are_the_clis(self):
        cli = {r["job"]: r for r in self.cli_json("results", str(self.sweep))}
        rows = self.client.results(self.sweep)
        self.assertEqual(len(rows), len(cli))
        compared = 0
        for r in rows:
            c = cli[r["job"]]
            self.assertEqual((r["role"], r["state"], r["seed"]), (c["role"], c["state"], c["seed"]))
            self.assertEqual(r.get("beta"), c["beta"])  # a follower shows his Alice's
            for name, value in r["metrics"].items():
                self.assertEqual(value, c["metrics"][name], (r["job"], name))
                compared += 1
        self.assertGreater(compared, 150)

    def test_groups_are_the_clis(self):
        by = ["role", "regularizer", "beta"]
        cli = self.cli_json("results", str(self.sweep), "--group-by", ",".join(by))
        groups = self.client.results(self.sweep, group_by=by)
        self.assertEqual(len(groups), len(cli))
        compared = 0
        for g in groups:
            c = next(x for x in cli if all(x[f] == g[f] for f in by))
            self.assertEqual(g["n"], c["n"])
            for name, stats in g.items():
                if isinstance(stats, dict) and name in c:
                    self.assertEqual(stats, c[name], name)
                    compared += 1
        self.assertGreater(compared, 50)

    def test_the_alice_only_fields_are_the_schemas(self):
        lines = self.stack.cli("fields").splitlines()[1:]
        alice_only = [l.split()[0] for l in lines if l.split()[1] == "alice" and l.split()[3] != "text"]
        self.assertEqual(sorted(alice_only), sorted(client_module.ALICE_FIELDS))

    def test_pandas_gives_a_data_frame_of_the_same_numbers(self):
        if self.pandas is None:
            self.skipTest("pandas is not installed")
        client_module.pandas = self.pandas
        frame = self.client.results(self.sweep)
        rows = {r["job"]: r for r in self.cli_json("results", str(self.sweep))}
        self.assertEqual(len(frame), len(rows))
        for _, r in frame[frame.role == "alice"].iterrows():
            self.assertEqual(r["i_action_bits"], rows[r["job"]]["metrics"]["i_action_bits"])
        grouped = self.client.results(self.sweep, group_by="role")
        self.assertIn("i_action_bits_mean", grouped.columns)
        curves = self.client.curves(1)
        self.assertEqual(list(curves["step"]), self.cli_json("curves", "1")["step"])

    def test_curves_and_policy_are_the_clis(self):
        for job in (1, 5):
            self.assertEqual(self.client.curves(job), self.cli_json("curves", str(job)))
        policy = self.client.policy(1)
        cli = self.cli_json("policy", "1")
        for key in ("game", "width", "height", "holdings", "goals", "actions", "digest", "pi"):
            self.assertEqual(policy[key], cli[key], key)

    def test_refusals_raise_with_the_coordinators_reason(self):
        with self.assertRaises(TellsError) as e:
            self.client.results("no-such-sweep")
        self.assertEqual(e.exception.code, grpc.StatusCode.NOT_FOUND)
        self.assertIn("no-such-sweep", str(e.exception))
        with self.assertRaises(TellsError) as e, Client("127.0.0.1:1", timeout=2) as nobody:
            nobody.sweeps()
        self.assertIn(e.exception.code, (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.DEADLINE_EXCEEDED))

    def test_reflection_lets_a_generic_client_list_and_call_the_api(self):
        Request, Stub = reflection_stubs()
        channel = grpc.insecure_channel(self.stack.address)
        stub = Stub(channel)

        def ask(**what):
            return next(stub.ServerReflectionInfo(iter([Request(**what)]), timeout=10))

        services = [s.name for s in ask(list_services="").list_services_response.service]
        self.assertIn("tells.v1.Tells", services)
        self.assertIn("tells.v1.Workers", services)
        # The API's files, dependencies first, into a pool of this client's own.
        pool, seen = descriptor_pool.DescriptorPool(), set()

        def add(response):
            for raw in response.file_descriptor_response.file_descriptor_proto:
                f = descriptor_pb2.FileDescriptorProto.FromString(raw)
                if f.name in seen:
                    continue
                for dep in f.dependency:
                    if dep not in seen:
                        add(ask(file_by_filename=dep))
                seen.add(f.name)
                pool.Add(f)

        add(ask(file_containing_symbol="tells.v1.Tells"))
        method = pool.FindServiceByName("tells.v1.Tells").FindMethodByName("List")
        factory = message_factory.MessageFactory(pool)
        request_class = factory.GetPrototype(method.input_type)
        reply_class = factory.GetPrototype(method.output_type)
        call = channel.unary_unary("/tells.v1.Tells/List", request_serializer=request_class.SerializeToString,
                                   response_deserializer=reply_class.FromString)
        reply = call(request_class(), timeout=10)
        self.assertEqual([s.name for s in reply.sweeps], [s["name"] for s in self.client.sweeps()])
        channel.close()


if __name__ == "__main__":
    unittest.main()
