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
 * components (name, FMU file name), inline parameter bindings, the system's own parameters (connectors
 * of kind parameter, the system's bindings, and their connections to components' parameters, whose
 * values follow the components' own), connections (with an optional linear transformation), the default
 * experiment and the master annotation (step, algorithm).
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
            comp.parameters.addAll(bindings(c, comp.name));
            components.put(comp.name, comp);
        }
        // the system's own parameters (connectors of kind "parameter") and their values (its bindings)
        Map<String, Parameter> systemValues = new LinkedHashMap<>();
        Element sysConnectors = ModelDescription.child(sys, "Connectors");
        if (sysConnectors != null) {
            for (Element c : ModelDescription.children(sysConnectors, "Connector")) {
                if (!"parameter".equals(c.getAttribute("kind")))
                    throw new IllegalArgumentException(name + ": system connector " + c.getAttribute("name")
                            + " of kind " + c.getAttribute("kind") + " is not supported by this host");
            }
        }
        for (Parameter p : bindings(sys, "the system")) systemValues.put(p.name, p);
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
                if (!c.hasAttribute("startElement")) {
                    // from a system parameter: its value goes to the connected parameter, after the component's own
                    Parameter v = systemValues.get(c.getAttribute("startConnector"));
                    Component end = components.get(c.getAttribute("endElement"));
                    if (end == null)
                        throw new IllegalArgumentException(name + ": parameter connection to unknown component "
                                + c.getAttribute("endElement"));
                    if (v != null) {
                        String value = v.value;
                        if (factor != 1.0 || offset != 0.0) {
                            if (!"Real".equals(v.type))
                                throw new IllegalArgumentException(name + ": a linear transformation of a " + v.type);
                            value = Double.toString(factor * Double.parseDouble(v.value) + offset);
                        }
                        end.parameters.add(new Parameter(c.getAttribute("endConnector"), v.type, value));
                    }
                    continue;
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

    /** The inline parameter bindings of a component or of the system, in document order. */
    private static List<Parameter> bindings(Element element, String what) {
        List<Parameter> out = new ArrayList<>();
        Element pbs = ModelDescription.child(element, "ParameterBindings");
        if (pbs == null) return out;
        for (Element pb : ModelDescription.children(pbs, "ParameterBinding")) {
            if (pb.hasAttribute("source"))
                throw new IllegalArgumentException(what + ": external parameter files are not supported");
            for (Element p : descendants(pb, "Parameter")) {
                for (Node n = p.getFirstChild(); n != null; n = n.getNextSibling()) {
                    if (n instanceof Element) {
                        Element v = (Element) n;
                        out.add(new Parameter(p.getAttribute("name"), v.getLocalName(), v.getAttribute("value")));
                    }
                }
            }
        }
        return out;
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
