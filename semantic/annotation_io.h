#pragma once

// Import and export of trunk / ground annotations between annotation files
// and the toolkit's tables in a side's COLMAP database
// (colmap_ext/annotation_store.h).
//
// Sources:
//  * A LabelMe folder: every *.json file directly inside it (sorted by
//    name), parsed and validated by colmap_ext/labelme.h.
//  * A COCO instance JSON file (one file, any number of images), see
//    ReadCocoAnnotations for the exact rules.
//
// Image matching (both sources): an annotation file names its image by
// LabelMe `imagePath` / COCO `file_name`. It is matched against the
// database's image names in this order: the exact name; the name after the
// last '/' (LabelMe usually writes "../color/000123.png"); the file stem
// ("000123") against the stems of the database names, which must then be
// unique. A LabelMe file without imagePath uses its own file stem. An image
// that matches nothing is an error naming the annotation file and the
// shape.
//
// Import semantics: everything is parsed and validated first, then every
// image's annotations are replaced in ONE transaction (re-import replaces,
// never duplicates; a LabelMe file without trunk / ground shapes clears its
// image's annotations). On any error nothing is written.

#include <string>
#include <vector>

#include "colmap_ext/annotation_store.h"
#include "colmap_ext/database.h"
#include "colmap_ext/labelme.h"

namespace treemorph {

// The annotations of one image as read from a source, before matching.
struct ImageAnnotations {
  std::string image_ref;  // imagePath / file_name as written (or the stem)
  std::string source;     // annotation file (COCO: "file.json#image <id>")
  int image_width = 0;
  int image_height = 0;
  std::vector<LabelMeShape> shapes;  // trunk / ground / other
};

// Every *.json file directly in `dir`, sorted by name. Throws InputError
// naming the file (and shape) for any file ReadLabelMe rejects, and naming
// `dir` when it is not a folder or holds no .json file.
std::vector<ImageAnnotations> ReadLabelMeDirectory(const std::string& dir);

// COCO instance JSON (images, annotations, categories):
//  * categories named "trunk" or "ground" (case-insensitive) are used; the
//    annotations of other categories are ignored.
//  * trunk: `segmentation` must be exactly one polygon [x1, y1, x2, y2, ...]
//    of >= 3 points (RLE masks are rejected). ground: a polygon, or, when
//    the segmentation is empty, the `bbox` [x, y, w, h] as a LabelMe
//    rectangle.
//  * Coordinates: COCO puts the top-left pixel's corner at (0, 0) (its
//    centre at 0.5, 0.5, as COLMAP); they are converted to the OpenCV
//    convention of LabelMe (-0.5) through colmap_ext/pixel_convention.h.
//  * Tree id, first found of: the annotation's attributes.tree_id (CVAT
//    exports), the annotation's tree_id, the image's tree_id or
//    attributes.tree_id, and finally the image file name: a stem of the form
//    "<frame>__<tree_id>" (double underscore, e.g. "000123__T-07.png") names
//    tree T-07 and image "000123" (matched by stem). No tree id at all is an
//    error. Ids must satisfy IsValidTreeId.
//  * Points must lie inside the image (IsInsideImage with the image's
//    width / height); no two annotations of one image may share kind and
//    tree id.
// Errors throw InputError naming the file and the annotation (index, id,
// image) or image entry.
std::vector<ImageAnnotations> ReadCocoAnnotations(const std::string& path);

// Reads `path`: a folder -> ReadLabelMeDirectory, a file ending in .json ->
// ReadCocoAnnotations (a single LabelMe file is recognised by its "shapes"
// member and read as LabelMe).
std::vector<ImageAnnotations> ReadAnnotationSource(const std::string& path);

// The database image name that `ref` refers to (rules above), or "" when
// none matches. Throws InputError(source, ...) when the stem is ambiguous.
std::string MatchImageName(const std::vector<std::string>& database_names,
                           const std::string& ref, const std::string& source);

struct ImportReport {
  int num_files = 0;   // image entries read
  int num_images = 0;  // images whose annotations were replaced
  int num_trunk = 0;
  int num_ground = 0;
  int num_other_ignored = 0;  // shapes with other labels
};

// Validates `annotations` against `db` (image names, image sizes against
// the image's camera, duplicates) and replaces the annotations of every
// image named, in one transaction. Two entries naming the same image are an
// error. Throws InputError naming the annotation file and shape.
ImportReport ImportAnnotations(
    Database& db, const std::vector<ImageAnnotations>& annotations);

struct ExportReport {
  int num_files = 0;
  int num_trunk = 0;
  int num_ground = 0;
};

// Writes one LabelMe file per annotated image into `dir` (created if
// missing): <image stem>.json with imagePath = the image name, imageWidth /
// imageHeight from the image's camera, the stored shapes (proposal flag
// kept). Files are written atomically; other files in `dir` are left alone.
ExportReport ExportAnnotations(const Database& db, const std::string& dir);

}  // namespace treemorph
