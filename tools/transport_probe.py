"""What a message costs on the wire, and what Zenoh's shared memory saves: a router, a publisher and a subscriber
(client mode, as the services run) as three processes on loopback; the CPU time each spends per message of SIZE
bytes, plain or from a shared-memory provider with shared memory enabled on all three. GAP seconds between
messages (default 0.001). Usage: GAP=0.01 python tools/transport_probe.py plain|shm SIZE COUNT"""
import json, os, sys, time, multiprocessing as mp
import zenoh

from optima.app.launcher import free_port


def conf(mode, shm, port, listen=False):
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        c.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    else:
        c.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    c.insert_json5("transport/shared_memory/enabled", "true" if shm else "false")
    return c

def cpu():
    t = os.times(); return t.user + t.system

def router(shm, port, ready, stop, out):
    s = zenoh.open(conf("router", shm, port, listen=True)); ready.set(); c0 = cpu()
    stop.wait(); out.put(("router", cpu() - c0)); s.close()

def sub(shm, port, count, ready, done, out):
    s = zenoh.open(conf("client", shm, port)); got = [0]; c0 = [0.0]
    def cb(sample):
        if got[0] == 0: c0[0] = cpu()
        b = sample.payload.to_bytes(); got[0] += 1
        if got[0] == count: out.put(("sub", cpu() - c0[0], len(b))); done.set()
    s.declare_subscriber("probe/x", cb); ready.set(); done.wait(120); s.close()

def pub(shm, port, size, count, out):
    s = zenoh.open(conf("client", shm, port)); p = s.declare_publisher("probe/x")
    data = os.urandom(size)
    provider = None
    if shm:
        import zenoh.shm as zs
        provider = zs.ShmProvider.default_backend(size * 64)
    time.sleep(1.0); c0 = cpu()
    for i in range(count + 50):
        if provider is not None:
            buf = provider.alloc(size, zs.BlockOn(zs.GarbageCollect()))
            buf[0:size] = data
            p.put(buf)
        else:
            p.put(data)
        time.sleep(float(os.environ.get("GAP", "0.001")))
    out.put(("pub", cpu() - c0)); time.sleep(1); s.close()

if __name__ == "__main__":
    mode, size, count = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    shm, port = mode == "shm", free_port()
    ctx = mp.get_context("spawn"); out = ctx.Queue()
    r_ready, stop, s_ready, done = ctx.Event(), ctx.Event(), ctx.Event(), ctx.Event()
    r = ctx.Process(target=router, args=(shm, port, r_ready, stop, out)); r.start(); r_ready.wait()
    time.sleep(0.5)
    sb = ctx.Process(target=sub, args=(shm, port, count, s_ready, done, out)); sb.start(); s_ready.wait()
    pb = ctx.Process(target=pub, args=(shm, port, size, count, out)); pb.start()
    done.wait(180); pb.join(); stop.set(); r.join(); sb.join()
    res = {}
    while not out.empty():
        k, v, *rest = out.get(); res[k] = v
    print(mode, size, {k: f"{1e6 * v / count:.0f} us/msg" for k, v in res.items()})
