# calib_report: the self-contained HTML calibration report of `calibctl
# report` (svg_plot: the SVG chart writer; joint_series: the plotted data;
# joint_accuracy: the per-joint verdict from the sigma band; report_html: the
# page; report_sections: its sections after the joints).
add_library(calib_report STATIC svg_plot.cc joint_series.cc joint_accuracy.cc report_html.cc
  report_sections.cc)
target_link_libraries(calib_report PUBLIC
  calib_messages
  calib_fit
  calib_curve_proto
  calib_stage_proto
  absl::status
  absl::statusor
  absl::strings
  absl::str_format
  absl::span
  absl::time)

calib_test(svg_plot_test DEPS calib_report tinyxml2::tinyxml2)
calib_test(joint_series_test DEPS calib_report)
calib_test(joint_accuracy_test DEPS calib_report)
calib_test(report_html_test DEPS calib_report tinyxml2::tinyxml2)
