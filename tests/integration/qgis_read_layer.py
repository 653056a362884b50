# Loads a GeoJSON URL as a QGIS vector layer (PyQGIS, headless) and prints what QGIS reads:
# validity, feature count, geometry type, fields and the first features' id, mode and vertices.
# Usage: QT_QPA_PLATFORM=offscreen python3 qgis_read_layer.py URL
import json
import sys

from qgis.core import QgsApplication, QgsVectorLayer, QgsWkbTypes

app = QgsApplication([], False)
app.initQgis()
layer = QgsVectorLayer(sys.argv[1], "segments", "ogr")
out = {"valid": layer.isValid()}
if layer.isValid():
    out["count"] = layer.featureCount()
    out["geometry"] = QgsWkbTypes.displayString(layer.wkbType())
    out["fields"] = [f.name() for f in layer.fields()]
    out["features"] = [{"id": f["id"], "mode": f["mode"], "vertices": len(list(f.geometry().vertices()))} for f in layer.getFeatures()]
print(json.dumps(out), flush=True)
del layer  # before exitQgis: a layer still alive when QGIS shuts down crashes it
app.exitQgis()
