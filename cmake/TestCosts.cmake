# Included by ctest (tests/CMakeLists.txt adds it to TEST_INCLUDE_FILES, after the GoogleTest
# suites' own lists): the COST of the suite's longest tests, their seconds under ASan+UBSan
# (scripts/sanitize asan, GCC -O1, at a load of 2 to 5; docs/testing.md). ctest -j starts tests
# in decreasing cost; without it, a fresh build folder (CI's) runs them in the order they are
# declared, and the longest ones, declared late, would leave one processor idle at the end. Once
# a folder has run its tests, ctest's own timings (Testing/Temporary/CTestCostData.txt) take
# over. A name that is not (or no longer) a test is ignored. The browser test (88 s), which takes
# both processors, has its COST where it is declared: it goes first, alone, then these.
foreach(entry IN ITEMS
    "Demo.TheDefaultMcmMissionFindsTheTargetsFliesTheGoBackAndWritesEveryOutput 131"
    "VehicleAtr.GoBackToADetectionItReportedFliesOverItAndRefusesAnUnknownId 92"
    "BenchSoak.NothingIsLostOrDuplicatedNoAttackIsAcceptedAndTheMosaicIsTheFaultFreeOne 60"
    "SubseaRestart.AVehicleKilledMidTransferResumesAndTheVesselsMosaicIsTheUninterruptedOnes 28"
    "BenchLoad.AFleetStationKeepsEveryVehiclesMosaicApartAndServesEveryPage 60"
    "LinkSecurity.AnAttackerOnTheChannelHasNothingActedUponAndTheMissionCompletes 23"
    "LinkIntegrity.AReconnectFloodOnBothPortsDisplacesNeitherDaemonAndEveryPartialArrives 35"
    "LinkIntegrity.APartialGivenUpAtItsTtlIsReportedLostAndTheStationFinishes 30"
    "VehicleLinkBudget.AdaptsEachPartialToArriveWithinTheDeadline 21"
    "VehicleLinkBudget.LeavesAPartialThatFitsAsConfigured 20"
    "Vehicle.GoBackDetoursAndIsExecutedWhenTheSecondLookIsDone 19"
    "FlsSim.SameFlagsGiveIdenticalBytesAndAnotherSeedDiffers 16"
    "Demo.LosesNothingOverALossyAcousticModem 14"
    "ResumableVehicle.AGoBackInProgressAtTheKillIsFlownOnAndItsRepeatIsAnsweredNotFlownAgain 14"
    "VehicleAtr.ADetectionNearAnExpectedTargetSendsThePartialWhateverTheCount 14"
    "LinkBudgetTool.WritesARowPerRunAndPerPartialWithPlots 13")
  string(REPLACE " " ";" entry "${entry}")
  list(GET entry 0 test)
  list(GET entry 1 cost)
  set_tests_properties(${test} PROPERTIES COST ${cost})
endforeach()
