package rendezvous.hosts;

import java.io.File;
import java.io.IOException;
import java.io.InputStream;
import java.util.ArrayList;
import java.util.LinkedHashMap;
import java.util.List;
import java.util.Map;
import java.util.zip.ZipEntry;
import java.util.zip.ZipFile;

import javax.xml.parsers.DocumentBuilderFactory;

import org.w3c.dom.Document;
import org.w3c.dom.Element;
import org.w3c.dom.Node;
import org.w3c.dom.NodeList;

/**
 * The parts of an FMI 2.0 modelDescription.xml this host needs, read straight from the .fmu (a zip):
 * every variable's name, value reference, causality and type, in document order, and each output's
 * declared dependencies (for the Gauss-Seidel order, as orchestrator/engine/algorithms.py's execution_order).
 */
final class ModelDescription {

    static final class Variable {
        final String name;
        final long vr;
        final String causality;
        final String type; // Real, Integer, Boolean, String, Enumeration
        final String start; // or null

        Variable(String name, long vr, String causality, String type, String start) {
            this.name = name;
            this.vr = vr;
            this.causality = causality;
            this.type = type;
            this.start = start;
        }
    }

    final String modelName;
    final List<Variable> variables = new ArrayList<>();
    final Map<String, Variable> byName = new LinkedHashMap<>();
    /** Output name -> whether it depends on any input directly (no "dependencies" attribute: yes). */
    final Map<String, Boolean> outputFeedthrough = new LinkedHashMap<>();

    private ModelDescription(Document doc) {
        Element root = doc.getDocumentElement();
        modelName = root.getAttribute("modelName");
        Element mv = child(root, "ModelVariables");
        for (Element sv : children(mv, "ScalarVariable")) {
            String type = null;
            String start = null;
            for (Node n = sv.getFirstChild(); n != null; n = n.getNextSibling()) {
                if (n instanceof Element) {
                    String tag = ((Element) n).getTagName();
                    if (tag.equals("Real") || tag.equals("Integer") || tag.equals("Boolean") || tag.equals("String")
                            || tag.equals("Enumeration")) {
                        type = tag;
                        start = ((Element) n).hasAttribute("start") ? ((Element) n).getAttribute("start") : null;
                    }
                }
            }
            String causality = sv.hasAttribute("causality") ? sv.getAttribute("causality") : "local";
            Variable v = new Variable(sv.getAttribute("name"), Long.parseLong(sv.getAttribute("valueReference")),
                    causality, type, start);
            variables.add(v);
            byName.put(v.name, v);
        }
        Element ms = child(root, "ModelStructure");
        Element outs = ms == null ? null : child(ms, "Outputs");
        if (outs != null) {
            for (Element u : children(outs, "Unknown")) {
                Variable v = variables.get(Integer.parseInt(u.getAttribute("index")) - 1);
                boolean ft = !u.hasAttribute("dependencies") || !u.getAttribute("dependencies").trim().isEmpty();
                outputFeedthrough.put(v.name, ft);
            }
        }
    }

    static ModelDescription read(File fmu) throws IOException {
        try (ZipFile z = new ZipFile(fmu)) {
            ZipEntry e = z.getEntry("modelDescription.xml");
            if (e == null) throw new IOException(fmu + ": no modelDescription.xml");
            try (InputStream in = z.getInputStream(e)) {
                return new ModelDescription(parse(in));
            }
        }
    }

    static Document parse(InputStream in) throws IOException {
        try {
            DocumentBuilderFactory f = DocumentBuilderFactory.newInstance();
            f.setNamespaceAware(true);
            return f.newDocumentBuilder().parse(in);
        } catch (IOException e) {
            throw e;
        } catch (Exception e) {
            throw new IOException(e);
        }
    }

    Variable variable(String name) {
        Variable v = byName.get(name);
        if (v == null) throw new IllegalArgumentException(modelName + ": no variable " + name);
        return v;
    }

    List<Variable> outputs(String type) {
        List<Variable> out = new ArrayList<>();
        for (Variable v : variables) {
            if (v.causality.equals("output") && v.type.equals(type)) out.add(v);
        }
        return out;
    }

    /** Elements named {@code local} (any namespace) directly under {@code e}. */
    static List<Element> children(Element e, String local) {
        List<Element> out = new ArrayList<>();
        NodeList nl = e.getChildNodes();
        for (int i = 0; i < nl.getLength(); ++i) {
            Node n = nl.item(i);
            if (n instanceof Element) {
                String name = n.getLocalName() != null ? n.getLocalName() : ((Element) n).getTagName();
                if (name.equals(local)) out.add((Element) n);
            }
        }
        return out;
    }

    static Element child(Element e, String local) {
        List<Element> l = children(e, local);
        return l.isEmpty() ? null : l.get(0);
    }
}
