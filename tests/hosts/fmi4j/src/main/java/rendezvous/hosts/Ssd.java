package rendezvous.hosts;

import java.io.File;
import java.io.FileInputStream;
import java.io.IOException;
import java.io.InputStream;
import java.util.ArrayList;
import java.util.LinkedHashMap;
import java.util.List;
import java.util.Map;

import org.w3c.dom.Element;
import org.w3c.dom.Node;
import org.w3c.dom.NodeList;

/**
 * The subset of an SSP 1.0 SystemStructureDescription (.ssd) that this project's scenarios use:
 * components (name, FMU file name), inline parameter bindings, connections (with an optional linear
 * transformation), the default experiment and the master annotation (step, algorithm).
 * Anything else that would change the run (external .ssv files, rate multiples) is refused.
 */
final class Ssd {

    static final class Parameter {
        final String name, type, value;

        Parameter(String name, String type, String value) {
            this.name = name;
            this.type = type;
            this.value = value;
        }
    }

    static final class Component {
        final String name, source;
        final List<Parameter> parameters = new ArrayList<>();

        Component(String name, String source) {
            this.name = name;
            this.source = source;
        }
    }

    static final class Connection {
        final String startElement, startConnector, endElement, endConnector;
        final double factor, offset;

        Connection(String se, String sc, String ee, String ec, double factor, double offset) {
            startElement = se;
            startConnector = sc;
            endElement = ee;
            endConnector = ec;
            this.factor = factor;
            this.offset = offset;
        }
    }

    final String name;
    final Map<String, Component> components = new LinkedHashMap<>();
    final List<Connection> connections = new ArrayList<>();
    double startTime = 0.0;
    Double stopTime, step;
    String algorithm;

    private Ssd(Element root) {
        name = root.getAttribute("name");
        Element sys = ModelDescription.child(root, "System");
        Element elements = ModelDescription.child(sys, "Elements");
        for (Element c : ModelDescription.children(elements, "Component")) {
            Component comp = new Component(c.getAttribute("name"), c.getAttribute("source"));
            Element pbs = ModelDescription.child(c, "ParameterBindings");
            if (pbs != null) {
                for (Element pb : ModelDescription.children(pbs, "ParameterBinding")) {
                    if (pb.hasAttribute("source"))
                        throw new IllegalArgumentException(comp.name + ": external parameter files are not supported");
                    for (Element p : descendants(pb, "Parameter")) {
                        for (Node n = p.getFirstChild(); n != null; n = n.getNextSibling()) {
                            if (n instanceof Element) {
                                Element v = (Element) n;
                                comp.parameters.add(new Parameter(p.getAttribute("name"), v.getLocalName(),
                                        v.getAttribute("value")));
                            }
                        }
                    }
                }
            }
            components.put(comp.name, comp);
        }
        Element conns = ModelDescription.child(sys, "Connections");
        if (conns != null) {
            for (Element c : ModelDescription.children(conns, "Connection")) {
                double factor = 1.0, offset = 0.0;
                List<Element> lt = descendants(c, "LinearTransformation");
                if (!lt.isEmpty()) {
                    Element t = lt.get(0);
                    if (t.hasAttribute("factor")) factor = Double.parseDouble(t.getAttribute("factor"));
                    if (t.hasAttribute("offset")) offset = Double.parseDouble(t.getAttribute("offset"));
                }
                connections.add(new Connection(c.getAttribute("startElement"), c.getAttribute("startConnector"),
                        c.getAttribute("endElement"), c.getAttribute("endConnector"), factor, offset));
            }
        }
        Element de = ModelDescription.child(root, "DefaultExperiment");
        if (de != null) {
            if (de.hasAttribute("startTime")) startTime = Double.parseDouble(de.getAttribute("startTime"));
            if (de.hasAttribute("stopTime")) stopTime = Double.parseDouble(de.getAttribute("stopTime"));
        }
        for (Element m : descendants(root, "Master")) {
            if (m.hasAttribute("step")) step = Double.parseDouble(m.getAttribute("step"));
            if (m.hasAttribute("algorithm")) algorithm = m.getAttribute("algorithm");
        }
        if (!descendants(root, "Rate").isEmpty())
            throw new IllegalArgumentException(name + ": rate multiples are not supported by this host");
    }

    static Ssd read(File f) throws IOException {
        try (InputStream in = new FileInputStream(f)) {
            return new Ssd(ModelDescription.parse(in).getDocumentElement());
        }
    }

    /** The FMU file of a component: its source's file name, in {@code fmuDir}. */
    File fmuFile(Component c, File fmuDir) {
        return new File(fmuDir, new File(c.source).getName());
    }

    static List<Element> descendants(Element e, String local) {
        List<Element> out = new ArrayList<>();
        NodeList nl = e.getElementsByTagNameNS("*", local);
        for (int i = 0; i < nl.getLength(); ++i) out.add((Element) nl.item(i));
        return out;
    }
}
