package rendezvous.hosts;

import java.io.BufferedWriter;
import java.io.File;
import java.io.FileWriter;
import java.io.IOException;
import java.math.BigDecimal;
import java.nio.ByteOrder;
import java.util.ArrayList;
import java.util.HashMap;
import java.util.HashSet;
import java.util.LinkedHashMap;
import java.util.List;
import java.util.Map;
import java.util.Set;

import no.ntnu.ihb.fmi4j.FmiStatus;
import no.ntnu.ihb.fmi4j.importer.fmi2.CoSimulationSlave;
import no.ntnu.ihb.fmi4j.importer.fmi2.Fmu;

/**
 * This project's FMUs in FMI4j (a JVM FMI 2.0 host, independent of fmpy), for tests/hosts/test_fmi4j.py.
 *
 * <pre>
 * Host plant  --fmu PLANT.fmu --step H --steps N --out OUT.csv [--set NAME=VALUE]...
 * Host system --ssd FILE.ssd --fmu-dir DIR [--step H] (--steps N | --stop T) --out OUT.csv
 *             [--set COMPONENT.NAME=VALUE]... [--thread-stack BYTES] [--no-pad-booleans]
 *             [--timeout SECONDS]
 * </pre>
 *
 * {@code plant}: one FMU alone, zero inputs, N steps of H; every output recorded at every
 * communication point. {@code system}: an SSP system run exactly as orchestrator/engine/execution.py's fmpy
 * Gauss-Seidel loop does it, call for call: instantiate every component (SSD order); per component
 * fmi2SetupExperiment(start, stop) then its parameter bindings (one set call per type); every
 * fmi2EnterInitializationMode; the connected values propagated in execution order until they settle;
 * every fmi2ExitInitializationMode; then at each macro step k (t = t0 + k H, never accumulated): the
 * inputs of every component in execution order from the current outputs, record, and each component
 * in execution order takes the newest outputs of the components already stepped and steps.
 *
 * <p>The CSV has the master's recorder's columns ("time", then per component its Real, Boolean and
 * Integer outputs as "component.variable"); every number is written so that it parses back to the same
 * double (Double.toString, checked; the exact decimal expansion otherwise).
 *
 * <p>{@code --timeout S}: a watchdog thread ends the JVM with System.exit(4) after S seconds, whatever
 * the simulation thread is doing (typically: still inside an fmi2DoStep). That is how a JVM exits with
 * an FMI call in flight on another thread (as on SIGINT or SIGTERM): shutdown hooks (FMI4j's
 * terminates, frees and unloads every FMU), then exit() runs the libraries' destructors while the
 * simulation thread is still in native code.
 *
 * <p>Exit status: 0 completed; 2 bad arguments or system; 3 an FMI call failed (the message says which,
 * where and when, on stderr); 4 the watchdog's timeout.
 */
public final class Host {

    /** An FMI call that returned Error, Fatal, Discard or Pending. */
    static final class FmuCallError extends Exception {
        FmuCallError(String component, String call, FmiStatus status, double t) {
            super(component + ": " + call + " returned " + status + " at t = " + t);
        }

        FmuCallError(String component, String call, FmiStatus status, double t, String why) {
            super(component + ": " + call + " not made at t = " + t + ": " + why);
        }
    }

    static final class Instance {
        final String name;
        final ModelDescription md;
        final Fmu fmu;
        final CoSimulationSlave slave;

        Instance(String name, File file) throws IOException {
            this.name = name;
            this.md = ModelDescription.read(file);
            this.fmu = Fmu.from(file);
            // visible = false, loggingOn = false: what the master passes (run_system's logging_on default)
            this.slave = fmu.asCoSimulationFmu().newInstance(name, false, false);
        }
    }

    /** Values passed from one source component to one destination component (as the engine's Link). */
    static final class Link {
        final String src, dst, type;
        final List<Long> srcVr = new ArrayList<>(), dstVr = new ArrayList<>();
        final List<Double> factor = new ArrayList<>(), offset = new ArrayList<>();
        long[] srcVrs, dstVrs;
        double[] fac, off;
        boolean identity;

        Link(String src, String dst, String type) {
            this.src = src;
            this.dst = dst;
            this.type = type;
        }

        void freeze() {
            srcVrs = srcVr.stream().mapToLong(Long::longValue).toArray();
            dstVrs = dstVr.stream().mapToLong(Long::longValue).toArray();
            fac = factor.stream().mapToDouble(Double::doubleValue).toArray();
            off = offset.stream().mapToDouble(Double::doubleValue).toArray();
            identity = true;
            for (int i = 0; i < fac.length; ++i) identity &= fac[i] == 1.0 && off[i] == 0.0;
        }
    }

    private static boolean padBooleans = true;
    private static volatile double time = 0.0;
    /** Set by our shutdown hook: the JVM is exiting, make no further FMI call. */
    private static volatile boolean stopping = false;

    /**
     * Called before every FMI call of the loop. When the JVM shuts down (System.exit, SIGINT, SIGTERM),
     * FMI4j's own shutdown hook terminates, frees and unloads every FMU, concurrently with this thread:
     * a call made after that would use a freed instance. This makes the loop stop instead.
     */
    static void guard(String what) throws FmuCallError {
        if (stopping) throw new FmuCallError("host", what, FmiStatus.NONE, time, "the JVM is shutting down");
    }

    // ------------------------------------------------------------------------------------------------
    // FMI calls, with their status checked
    // ------------------------------------------------------------------------------------------------
    static void check(Instance in, String call, FmiStatus st) throws FmuCallError {
        if (st != FmiStatus.OK && st != FmiStatus.Warning) throw new FmuCallError(in.name, call, st, time);
    }

    static void check(Instance in, String call, boolean ok) throws FmuCallError {
        if (!ok) check(in, call, in.slave.getLastStatus());
    }

    /**
     * fmi2SetBoolean through FMI4j 0.38.0.
     *
     * <p>FMI4j's JNI function (fmi-native-import/src/main/cpp/fmi2/fmi2.cpp, Fmi2Library.setBoolean) takes
     * the Java boolean[] with GetBooleanArrayElements, which gives one jboolean (unsigned char, 1 byte)
     * per element, and passes that pointer cast to {@code fmi2Boolean*} (int, 4 bytes) with nvr =
     * vr.length. The FMU therefore reads value i from bytes 4i..4i+3 of the array: with [false, true]
     * value 0 is the int 0x??0100 (true) and value 1 is read past the end of the JVM's copy of the array
     * (garbage). Workaround: for n booleans pass a boolean[] of 4n elements where element 4i holds value
     * i and the other three are false, so that on a little-endian machine int i is exactly 0 or 1 (on a
     * big-endian one the value goes into element 4i+3). fmi2GetBoolean has no such problem (FMI4j
     * reads into an fmi2Boolean buffer and converts each value). {@code --no-pad-booleans} shows the
     * problem.
     */
    static FmiStatus writeBooleans(CoSimulationSlave s, long[] vr, boolean[] values) {
        if (!padBooleans) return s.writeBoolean(vr, values);
        boolean[] padded = new boolean[4 * values.length];
        int at = ByteOrder.nativeOrder() == ByteOrder.LITTLE_ENDIAN ? 0 : 3;
        for (int i = 0; i < values.length; ++i) padded[4 * i + at] = values[i];
        return s.writeBoolean(vr, padded);
    }

    static void setParameters(Instance in, List<String[]> nameValues) throws FmuCallError {
        // one set call per type, types in the order they first appear (orchestrator/engine/instance.py FMUInstance.set)
        Map<String, List<String[]>> groups = new LinkedHashMap<>();
        for (String[] nv : nameValues) {
            ModelDescription.Variable v = in.md.variable(nv[0]);
            groups.computeIfAbsent(v.type, k -> new ArrayList<>()).add(nv);
        }
        for (Map.Entry<String, List<String[]>> g : groups.entrySet()) {
            List<String[]> l = g.getValue();
            long[] vr = new long[l.size()];
            for (int i = 0; i < vr.length; ++i) vr[i] = in.md.variable(l.get(i)[0]).vr;
            switch (g.getKey()) {
                case "Real": {
                    double[] x = new double[vr.length];
                    for (int i = 0; i < x.length; ++i) x[i] = Double.parseDouble(l.get(i)[1].trim());
                    check(in, "fmi2SetReal", in.slave.writeReal(vr, x));
                    break;
                }
                case "Integer":
                case "Enumeration": {
                    int[] x = new int[vr.length];
                    for (int i = 0; i < x.length; ++i) x[i] = (int) Double.parseDouble(l.get(i)[1].trim());
                    check(in, "fmi2SetInteger", in.slave.writeInteger(vr, x));
                    break;
                }
                case "Boolean": {
                    boolean[] x = new boolean[vr.length];
                    for (int i = 0; i < x.length; ++i) x[i] = parseBoolean(l.get(i)[1]);
                    check(in, "fmi2SetBoolean", writeBooleans(in.slave, vr, x));
                    break;
                }
                default: {
                    String[] x = new String[vr.length];
                    for (int i = 0; i < x.length; ++i) x[i] = l.get(i)[1];
                    check(in, "fmi2SetString", in.slave.writeString(vr, x));
                }
            }
        }
    }

    static boolean parseBoolean(String s) {
        String t = s.trim().toLowerCase();
        if (t.equals("true") || t.equals("1")) return true;
        if (t.equals("false") || t.equals("0")) return false;
        throw new IllegalArgumentException(s + " is not a Boolean");
    }

    /** One read of a source's values and one write of them into the destination (orchestrator/engine/execution.py _transfer). */
    static double[] transfer(Map<String, Instance> inst, Link lk) throws FmuCallError {
        guard(lk.src + " -> " + lk.dst);
        Instance a = inst.get(lk.src), b = inst.get(lk.dst);
        int n = lk.srcVrs.length;
        switch (lk.type) {
            case "Real": {
                double[] x = new double[n];
                check(a, "fmi2GetReal", a.slave.readReal(lk.srcVrs, x));
                double[] y = x;
                if (!lk.identity) {
                    y = new double[n];
                    for (int i = 0; i < n; ++i) y[i] = x[i] * lk.fac[i] + lk.off[i];
                }
                check(b, "fmi2SetReal", b.slave.writeReal(lk.dstVrs, y));
                return x;
            }
            case "Integer":
            case "Enumeration": {
                int[] x = new int[n];
                check(a, "fmi2GetInteger", a.slave.readInteger(lk.srcVrs, x));
                check(b, "fmi2SetInteger", b.slave.writeInteger(lk.dstVrs, x));
                return null;
            }
            case "Boolean": {
                boolean[] x = new boolean[n];
                check(a, "fmi2GetBoolean", a.slave.readBoolean(lk.srcVrs, x));
                check(b, "fmi2SetBoolean", writeBooleans(b.slave, lk.dstVrs, x));
                return null;
            }
            default: {
                String[] x = new String[n];
                check(a, "fmi2GetString", a.slave.readString(lk.srcVrs, x));
                check(b, "fmi2SetString", b.slave.writeString(lk.dstVrs, x));
                return null;
            }
        }
    }

    static void doStep(Instance in, double t, double h) throws FmuCallError {
        guard(in.name + ".fmi2DoStep");
        // the wrapper's doStep: CoSimulationSlave.doStep refuses a step that ends after the stop time by
        // one rounding error (t0 + k H + H), which the master does not
        check(in, "fmi2DoStep", in.slave.getWrapper().doStep(t, h, true));
    }

    // ------------------------------------------------------------------------------------------------
    // Recording (the master's Recorder: per component, Real outputs, then Boolean, then Integer)
    // ------------------------------------------------------------------------------------------------
    static final class Recorder {
        final List<Object[]> groups = new ArrayList<>(); // {Instance, type, long[] vrs}
        final List<String> names = new ArrayList<>();
        final BufferedWriter out;
        final StringBuilder sb = new StringBuilder();

        Recorder(Map<String, Instance> inst, File file) throws IOException {
            for (Instance in : inst.values()) {
                for (String kind : new String[] {"Real", "Boolean", "Integer"}) {
                    List<ModelDescription.Variable> vs = new ArrayList<>();
                    for (ModelDescription.Variable v : in.md.variables) {
                        if (!v.causality.equals("output")) continue;
                        String k = v.type.equals("Enumeration") ? "Integer" : v.type;
                        if (k.equals(kind)) vs.add(v);
                    }
                    if (vs.isEmpty()) continue;
                    long[] vr = new long[vs.size()];
                    for (int i = 0; i < vr.length; ++i) {
                        vr[i] = vs.get(i).vr;
                        names.add(in.name + "." + vs.get(i).name);
                    }
                    groups.add(new Object[] {in, kind, vr});
                }
            }
            out = new BufferedWriter(new FileWriter(file));
            out.write("time");
            for (String n : names) out.write("," + n);
            out.write("\n");
        }

        void row(double t) throws FmuCallError, IOException {
            guard("record");
            sb.setLength(0);
            sb.append(num(t));
            for (Object[] g : groups) {
                Instance in = (Instance) g[0];
                long[] vr = (long[]) g[2];
                switch ((String) g[1]) {
                    case "Real": {
                        double[] x = new double[vr.length];
                        check(in, "fmi2GetReal", in.slave.readReal(vr, x));
                        for (double d : x) sb.append(',').append(num(d));
                        break;
                    }
                    case "Boolean": {
                        boolean[] x = new boolean[vr.length];
                        check(in, "fmi2GetBoolean", in.slave.readBoolean(vr, x));
                        for (boolean b : x) sb.append(',').append(b ? "1.0" : "0.0");
                        break;
                    }
                    default: {
                        int[] x = new int[vr.length];
                        check(in, "fmi2GetInteger", in.slave.readInteger(vr, x));
                        for (int i : x) sb.append(',').append(num(i));
                    }
                }
            }
            out.write(sb.append('\n').toString());
            out.flush(); // a run that dies keeps its rows
        }

        void close() throws IOException {
            out.close();
        }
    }

    /** A text that parses back (Python's float(), Java's parseDouble) to exactly {@code x}. */
    static String num(double x) {
        String s = Double.toString(x);
        if (Double.isNaN(x) || Double.isInfinite(x)) return s; // NaN, Infinity, -Infinity: float() reads them
        if (Double.doubleToRawLongBits(Double.parseDouble(s)) == Double.doubleToRawLongBits(x)) return s;
        return new BigDecimal(x).toString(); // the exact value: always reads back
    }

    // ------------------------------------------------------------------------------------------------
    // The Gauss-Seidel order (orchestrator/engine/algorithms.py execution_order)
    // ------------------------------------------------------------------------------------------------
    static List<String> executionOrder(Ssd ssd, Map<String, Instance> inst) {
        List<String> names = new ArrayList<>(ssd.components.keySet());
        Map<String, Set<String>> edges = new HashMap<>();
        for (String n : names) edges.put(n, new HashSet<>());
        for (Ssd.Connection c : ssd.connections) {
            if (c.startElement.equals(c.endElement)) continue;
            Boolean ft = inst.get(c.startElement).md.outputFeedthrough.get(c.startConnector);
            if (ft != null && ft) edges.get(c.startElement).add(c.endElement);
        }
        Map<String, Integer> indeg = new HashMap<>();
        for (String n : names) indeg.put(n, 0);
        for (String a : names) for (String b : edges.get(a)) indeg.put(b, indeg.get(b) + 1);
        List<String> order = new ArrayList<>(), ready = new ArrayList<>();
        for (String n : names) if (indeg.get(n) == 0) ready.add(n);
        while (!ready.isEmpty()) {
            String n = ready.remove(0);
            order.add(n);
            List<String> next = new ArrayList<>(edges.get(n));
            next.sort((x, y) -> names.indexOf(x) - names.indexOf(y));
            for (String b : next) {
                indeg.put(b, indeg.get(b) - 1);
                if (indeg.get(b) == 0) ready.add(b);
            }
            ready.sort((x, y) -> names.indexOf(x) - names.indexOf(y));
        }
        if (order.size() < names.size())
            throw new IllegalArgumentException(ssd.name + ": algebraic loop: no Gauss-Seidel order");
        return order;
    }

    // ------------------------------------------------------------------------------------------------
    // The runs
    // ------------------------------------------------------------------------------------------------
    static final Map<String, Instance> instances = new LinkedHashMap<>();

    static void runPlant(Map<String, String> opt, List<String> sets) throws Exception {
        double h = Double.parseDouble(req(opt, "--step"));
        int n = Integer.parseInt(req(opt, "--steps"));
        Instance in = new Instance("plant", new File(req(opt, "--fmu")));
        instances.put(in.name, in);
        List<String[]> params = new ArrayList<>();
        for (String s : sets) params.add(split(s, "="));
        time = 0.0;
        // start 0, stop n h, no tolerance: what fmpy's setupExperiment(startTime=0, stopTime=n*h) passes
        check(in, "fmi2SetupExperiment", in.slave.setupExperiment(0.0, n * h, 0.0));
        if (!params.isEmpty()) setParameters(in, params);
        check(in, "fmi2EnterInitializationMode", in.slave.enterInitializationMode());
        check(in, "fmi2ExitInitializationMode", in.slave.exitInitializationMode());
        Recorder rec = new Recorder(instances, new File(req(opt, "--out")));
        try {
            for (int k = 0; ; ++k) {
                double t = k * h;
                time = t;
                rec.row(t);
                if (k == n) break;
                doStep(in, t, h);
            }
        } finally {
            rec.close();
        }
        System.out.println("completed: " + n + " steps of " + h + " s");
    }

    static void runSystem(Map<String, String> opt, List<String> sets) throws Exception {
        File ssdFile = new File(req(opt, "--ssd"));
        Ssd ssd = Ssd.read(ssdFile);
        File fmuDir = new File(req(opt, "--fmu-dir"));
        if (ssd.algorithm != null && !ssd.algorithm.equals("gauss-seidel"))
            throw new IllegalArgumentException(ssd.name + ": algorithm " + ssd.algorithm + ": only gauss-seidel");
        double h = opt.containsKey("--step") ? Double.parseDouble(opt.get("--step")) : ssd.step;
        double t0 = ssd.startTime;
        int n;
        double stop;
        if (opt.containsKey("--steps")) {
            n = Integer.parseInt(opt.get("--steps"));
            stop = t0 + n * h;
        } else {
            stop = opt.containsKey("--stop") ? Double.parseDouble(opt.get("--stop")) : ssd.stopTime;
            double ratio = (stop - t0) / h;
            n = (int) Math.round(ratio);
            if (n < 1 || Math.abs(ratio - n) > 1e-9 * Math.max(1.0, n))
                throw new IllegalArgumentException("stop time " + stop + " is not a whole number of steps " + h);
        }
        Map<String, List<String[]>> overrides = new HashMap<>();
        for (String s : sets) {
            String[] cv = split(s, "=");
            String[] c = split(cv[0], ".");
            overrides.computeIfAbsent(c[0], k -> new ArrayList<>()).add(new String[] {c[1], cv[1]});
        }
        for (Ssd.Component c : ssd.components.values()) instances.put(c.name, new Instance(c.name, ssd.fmuFile(c, fmuDir)));
        List<String> order = executionOrder(ssd, instances);
        System.out.println("order " + String.join(" -> ", order));

        // links, keyed (source, destination, type) in the order of the connections; per destination
        Map<String, Link> byKey = new LinkedHashMap<>();
        for (Ssd.Connection c : ssd.connections) {
            ModelDescription.Variable a = instances.get(c.startElement).md.variable(c.startConnector);
            ModelDescription.Variable b = instances.get(c.endElement).md.variable(c.endConnector);
            String key = c.startElement + "\0" + c.endElement + "\0" + a.type + "\0" + b.type;
            Link lk = byKey.computeIfAbsent(key, k -> new Link(c.startElement, c.endElement, a.type));
            lk.srcVr.add(a.vr);
            lk.dstVr.add(b.vr);
            lk.factor.add(c.factor);
            lk.offset.add(c.offset);
        }
        Map<String, List<Link>> byDst = new LinkedHashMap<>();
        for (String name : instances.keySet()) byDst.put(name, new ArrayList<>());
        for (Link lk : byKey.values()) {
            lk.freeze();
            byDst.get(lk.dst).add(lk);
        }

        // initialisation (orchestrator/engine/execution.py Execution._initialize)
        time = t0;
        for (Ssd.Component c : ssd.components.values()) {
            Instance in = instances.get(c.name);
            check(in, "fmi2SetupExperiment", in.slave.setupExperiment(t0, stop, 0.0)); // no tolerance, stop defined
            List<String[]> params = new ArrayList<>();
            Map<String, String> merged = new LinkedHashMap<>();
            for (Ssd.Parameter p : c.parameters) merged.put(p.name, p.value);
            for (String[] nv : overrides.getOrDefault(c.name, List.of())) merged.put(nv[0], nv[1]);
            for (Map.Entry<String, String> e : merged.entrySet()) params.add(new String[] {e.getKey(), e.getValue()});
            if (!params.isEmpty()) setParameters(in, params);
        }
        for (Instance in : instances.values()) check(in, "fmi2EnterInitializationMode", in.slave.enterInitializationMode());
        List<Link> links = new ArrayList<>();
        for (String c : order) links.addAll(byDst.get(c));
        Map<Link, double[]> last = new HashMap<>();
        for (int it = 0; it < instances.size() + 2; ++it) {
            boolean changed = false;
            for (Link lk : links) {
                transfer(instances, lk);
                if (!lk.type.equals("Real")) continue;
                Instance src = instances.get(lk.src);
                double[] x = new double[lk.srcVrs.length];
                check(src, "fmi2GetReal", src.slave.readReal(lk.srcVrs, x));
                double[] prev = last.get(lk);
                boolean same = prev != null;
                for (int i = 0; same && i < x.length; ++i) same = prev[i] == x[i]; // as Python's float ==
                if (!same) {
                    last.put(lk, x);
                    changed = true;
                }
            }
            if (!changed) break;
        }
        for (Instance in : instances.values()) check(in, "fmi2ExitInitializationMode", in.slave.exitInitializationMode());

        // the loop (orchestrator/engine/execution.py Execution._loop with fmpy calls, gauss-seidel)
        Recorder rec = new Recorder(instances, new File(req(opt, "--out")));
        int k = 0;
        try {
            for (k = 0; k <= n; ++k) {
                double t = t0 + k * h;
                time = t;
                for (String c : order) for (Link lk : byDst.get(c)) transfer(instances, lk);
                rec.row(t);
                if (k == n) break;
                Set<String> stepped = new HashSet<>();
                for (String c : order) {
                    for (Link lk : byDst.get(c)) if (stepped.contains(lk.src)) transfer(instances, lk);
                    doStep(instances.get(c), t, h);
                    stepped.add(c);
                }
            }
        } finally {
            rec.close();
        }
        System.out.println("completed: " + n + " macro steps to t = " + (t0 + n * h) + " s");
    }

    static String req(Map<String, String> opt, String key) {
        String v = opt.get(key);
        if (v == null) throw new IllegalArgumentException("missing " + key);
        return v;
    }

    static String[] split(String s, String sep) {
        int i = s.indexOf(sep);
        if (i < 0) throw new IllegalArgumentException(s + ": expected ...'" + sep + "'...");
        return new String[] {s.substring(0, i), s.substring(i + sep.length())};
    }

    static void closeAll() {
        for (Instance in : instances.values()) {
            try {
                in.fmu.close(); // fmi2Terminate (if not yet), fmi2FreeInstance, unload, delete the extracted files
            } catch (Throwable e) {
                System.err.println("warning: closing " + in.name + ": " + e);
            }
        }
        instances.clear();
    }

    public static void main(String[] args) throws Exception {
        if (args.length < 1 || !(args[0].equals("plant") || args[0].equals("system"))) {
            System.err.println("usage: Host plant|system --option value ... (see the class comment)");
            System.exit(2);
        }
        Map<String, String> opt = new HashMap<>();
        List<String> sets = new ArrayList<>();
        for (int i = 1; i < args.length; ++i) {
            String a = args[i];
            if (a.equals("--no-pad-booleans")) {
                padBooleans = false;
            } else if (a.equals("--set") && i + 1 < args.length) {
                sets.add(args[++i]);
            } else if (a.startsWith("--") && i + 1 < args.length) {
                opt.put(a, args[++i]);
            } else {
                System.err.println("bad argument " + a);
                System.exit(2);
            }
        }
        Runtime.getRuntime().addShutdownHook(new Thread(() -> stopping = true, "stop-the-loop"));
        final int[] code = {0};
        Runnable body = () -> {
            try {
                if (args[0].equals("plant")) runPlant(opt, sets);
                else runSystem(opt, sets);
            } catch (FmuCallError e) {
                System.err.println("FMU error: " + e.getMessage());
                code[0] = 3;
            } catch (IllegalArgumentException e) {
                System.err.println("error: " + e.getMessage());
                code[0] = 2;
            } catch (Exception e) {
                e.printStackTrace();
                code[0] = 1;
            } finally {
                closeAll();
            }
        };
        if (opt.containsKey("--timeout")) {
            double limit = Double.parseDouble(opt.get("--timeout"));
            Thread dog = new Thread(() -> {
                try {
                    Thread.sleep((long) (limit * 1000));
                } catch (InterruptedException e) {
                    return;
                }
                System.err.println("timeout: the simulation is still running after " + limit + " s (macro step from t = "
                        + time + "): exiting the JVM");
                System.err.flush();
                System.exit(4);
            }, "watchdog");
            dog.setDaemon(true);
            dog.start();
        }
        if (opt.containsKey("--thread-stack")) {
            // run on a thread of this stack size instead of the launcher's main thread
            Thread th = new Thread(null, body, "simulation", Long.parseLong(opt.get("--thread-stack")));
            th.start();
            th.join();
        } else {
            body.run();
        }
        System.out.flush();
        System.exit(code[0]);
    }
}
